"""Runs of True in a boolean mask: valid stretches, events above a level."""

from __future__ import annotations

import numpy as np

__all__ = ["runs", "longest_run"]


def runs(mask: np.ndarray, *, bridge: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Start and stop (exclusive) of every run of True in ``mask``.

    Parameters
    ----------
    mask : ndarray of bool, shape (n,)
    bridge : int
        Runs separated by at most this many False samples are one run
        (0: only adjacent True samples).

    Returns
    -------
    starts, stops : ndarray of int, shape (n_runs,)
        ``mask[starts[k]:stops[k]]`` is the k-th run, in order; empty without a True.
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 1:
        raise ValueError(f"runs needs a 1-D mask, got shape {m.shape}")
    edges = np.flatnonzero(np.diff(np.concatenate([[False], m, [False]]).astype(np.int8)))
    starts, stops = edges[::2], edges[1::2]
    if bridge > 0 and starts.size > 1:
        apart = starts[1:] - stops[:-1] > bridge
        starts = np.concatenate([starts[:1], starts[1:][apart]])
        stops = np.concatenate([stops[:-1][apart], stops[-1:]])
    return starts, stops


def longest_run(mask: np.ndarray) -> tuple[int, int]:
    """``(start, stop)`` of the longest run of True (the first of equal ones).

    Raises
    ------
    ValueError
        ``mask`` has no True.
    """
    starts, stops = runs(mask)
    if starts.size == 0:
        raise ValueError("longest_run: the mask has no True sample")
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])
