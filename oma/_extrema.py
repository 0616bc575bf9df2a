"""Extrema of a decaying oscillation, one per half cycle: what EFDD and the log decrement fit their envelope to."""

from __future__ import annotations

import numpy as np

__all__ = ["zero_crossings", "half_cycle_extrema"]


def zero_crossings(y: np.ndarray) -> np.ndarray:
    """Indices ``k`` where ``y`` changes sign between samples ``k`` and ``k + 1`` (an exact zero is no crossing).

    Parameters
    ----------
    y : ndarray, shape (n,)

    Returns
    -------
    ndarray of int, shape (n_crossings,)
    """
    s = np.sign(y)
    return np.nonzero(s[:-1] * s[1:] < 0)[0]


def half_cycle_extrema(y: np.ndarray, sample_rate_hz: float,
                       crossings: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The largest ``|y|`` between each two consecutive zero crossings, refined by a parabola through 3 samples.

    Parameters
    ----------
    y : ndarray, shape (n,)
        A (band-passed) free decay or a correlation function, any unit.
    sample_rate_hz : float
        Samples per second of ``y``.
    crossings : ndarray of int, optional
        :func:`zero_crossings` of ``y``, when already computed.

    Returns
    -------
    times_s : ndarray, shape (n_extrema,)
        Time of each extremum (s from sample 0), between samples.
    amplitudes : ndarray, shape (n_extrema,)
        Its absolute value at the parabola's vertex (unit of ``y``).
    """
    zc = zero_crossings(y) if crossings is None else crossings
    times, amps = [], []
    for a, b in zip(zc[:-1], zc[1:]):
        seg = np.abs(y[a + 1 : b + 1])
        if seg.size == 0:
            continue
        k = a + 1 + int(np.argmax(seg))
        if 0 < k < y.size - 1:
            y0, y1, y2 = abs(y[k - 1]), abs(y[k]), abs(y[k + 1])
            den = y0 - 2 * y1 + y2
            d = 0.5 * (y0 - y2) / den if den != 0 else 0.0
            times.append((k + d) / sample_rate_hz)
            amps.append(y1 - 0.25 * (y0 - y2) * d)
        else:
            times.append(k / sample_rate_hz)
            amps.append(abs(y[k]))
    return np.asarray(times), np.asarray(amps)
