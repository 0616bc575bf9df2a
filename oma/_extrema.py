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
    y = np.asarray(y)
    zc = np.asarray(zc)
    # a few half cycles are quicker in the loop below (measured: equal at ~16 crossings, 25x quicker at 900)
    if y.dtype == np.float64 and y.ndim == 1 and zc.size > 16 and np.all(np.diff(zc) > 0) \
            and zc[0] >= -1 and zc[-1] < y.size - 1:
        return _half_cycle_extrema_vectorised(y, sample_rate_hz, zc)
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


def _half_cycle_extrema_vectorised(y: np.ndarray, sample_rate_hz: float,
                                   zc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`half_cycle_extrema`'s loop for float64 ``y`` and increasing crossings, as array operations.

    The same numbers bit for bit (the same first argmax of each half cycle, the same operations in the same
    order on the same doubles): EFDD calls it for every bell of every block, where the loop took a third of
    the battery's identification (0.56 s of 1.7 s on 10 minutes of 10 channels).
    """
    lo, hi = int(zc[0]) + 1, int(zc[-1]) + 1  # the half cycles cover y[lo:hi], the k-th from zc[k] + 1 to zc[k + 1]
    a = np.abs(y[lo:hi])
    starts = zc[:-1] - zc[0]
    peak = np.maximum.reduceat(a, starts)
    seg = np.repeat(np.arange(starts.size), np.diff(zc))
    hit = np.flatnonzero(a == peak[seg])
    # the first sample of each half cycle that reaches its maximum: np.argmax's choice
    first = hit[np.unique(seg[hit], return_index=True)[1]]
    k = lo + first
    inner = (k > 0) & (k < y.size - 1)
    km, kp = np.clip(k - 1, 0, y.size - 1), np.clip(k + 1, 0, y.size - 1)
    y0, y1, y2 = np.abs(y[km]), np.abs(y[k]), np.abs(y[kp])
    den = y0 - 2 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(den != 0, 0.5 * (y0 - y2) / den, 0.0)
    d = np.where(inner, d, 0.0)
    times = np.where(inner, (k + d) / sample_rate_hz, k / sample_rate_hz)
    amps = np.where(inner, y1 - 0.25 * (y0 - y2) * d, y1)
    return times, amps
