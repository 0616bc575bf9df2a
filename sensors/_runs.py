"""Runs of True in a boolean mask: the one helper for sensors/ (reader holes, writer gaps)."""

from __future__ import annotations

import numpy as np


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and stops (exclusive) of the runs of True in a 1-D mask.

    Parameters
    ----------
    mask : (n,) bool (anything numpy casts to bool).

    Returns
    -------
    starts, stops : (k,) int64 arrays, ``mask[starts[i]:stops[i]]`` all True, the runs in order;
        empty when the mask holds no True.
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 1:
        raise ValueError(f"mask must be 1-D, got shape {m.shape}")
    d = np.diff(np.concatenate(([0], m.astype(np.int8), [0])))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)
