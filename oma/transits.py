"""Detection of cabin transits: large, short events on the battery sensors.

The paper identified the roller battery's modes on windows without vehicle
transits. A transit shows as a burst of vibration, many times the ambient
level, followed by the structure's ring-down. Per channel, the standard
deviation in short windows is compared with its median over the record; a
window whose largest ratio over the channels exceeds ``threshold`` starts an
event, which is extended on both sides while the ratio stays above
``release`` (this captures the ring-down), then padded by ``margin_s``.
"""

from __future__ import annotations

import warnings

import numpy as np

from .spectral import _array_like

__all__ = ["detect_transits", "window_levels"]


def window_levels(data: np.ndarray, sample_rate_hz: float, window_s: float = 2.0) -> np.ndarray:
    """Per-channel standard deviation in consecutive windows, shape (n_channels, n_windows).

    Computed block by block (memory-mapped arrays are fine); windows holding
    a NaN or inf give NaN.
    """
    x = _array_like(data)
    if x.ndim == 1:
        x = x[None, :]
    w = max(1, int(round(window_s * sample_rate_hz)))
    n_win = x.shape[1] // w
    out = np.full((x.shape[0], n_win), np.nan)
    step = max(1, (1 << 22) // max(w * x.shape[0], 1))
    for k0 in range(0, n_win, step):
        k1 = min(n_win, k0 + step)
        blk = np.asarray(x[:, k0 * w : k1 * w], dtype=np.float64).reshape(x.shape[0], k1 - k0, w)
        with np.errstate(invalid="ignore", over="ignore"):
            sd = blk.std(axis=-1)
        out[:, k0:k1] = np.where(np.isfinite(sd), sd, np.nan)
    return out


def detect_transits(
    data: np.ndarray,
    sample_rate_hz: float,
    *,
    channels: list[int] | None = None,
    window_s: float = 2.0,
    threshold: float = 5.0,
    release: float = 1.5,
    margin_s: float = 2.0,
    post_margin_s: float | None = None,
) -> list[tuple[int, int]]:
    """Sample intervals ``[start, stop)`` of transit-like events.

    Parameters
    ----------
    data : ndarray, shape (n_channels, n_samples)
        Accelerations (any unit), time last; NaN allowed.
    sample_rate_hz : float
    channels : list of int, optional
        Rows to use (e.g. the battery sensors); default all.
    window_s : float
        Analysis window (s).
    threshold : float
        Start an event where a channel's window std exceeds ``threshold`` times
        its median window std (the median ignores the rare events).
    release : float
        Extend the event while the ratio stays above ``release``.
    margin_s : float
        Padding added before each event (s), and after it when
        ``post_margin_s`` is None.
    post_margin_s : float, optional
        Padding after each event (s): the residual ring-down once the window
        ratio is below ``release``, e.g. 3 time constants ``3 / (zeta w)`` of
        the lowest mode (about 2 s at 5 Hz and 5 %).

    Returns
    -------
    list of (int, int), merged and sorted; empty when no event.
    """
    if sample_rate_hz <= 0:
        raise ValueError("sample_rate_hz must be > 0")
    if not (threshold > release > 0):
        raise ValueError(f"need threshold > release > 0, got {threshold} and {release}")
    x = data if channels is None else np.asarray(data)[channels]
    lev = window_levels(x, sample_rate_hz, window_s)
    if lev.shape[1] < 3:
        return []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-missing channel has no median
        med = np.nanmedian(lev, axis=1)
    med = np.where(med > 0, med, np.inf)
    with np.errstate(invalid="ignore"):
        ratio = np.nanmax(np.where(np.isfinite(lev), lev / med[:, None], 0.0), axis=0)
    hot = ratio > threshold
    if not hot.any():
        return []
    warm = ratio > release
    # Grow each hot run over the adjacent warm windows.
    ev = hot.copy()
    idx = np.nonzero(warm)[0]
    # Label warm runs and keep the ones containing a hot window.
    breaks = np.nonzero(np.diff(idx) > 1)[0]
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    stops = np.concatenate([idx[breaks], [idx[-1]]]) + 1
    w = int(round(window_s * sample_rate_hz))
    m = int(round(margin_s * sample_rate_hz))
    m_post = m if post_margin_s is None else int(round(post_margin_s * sample_rate_hz))
    n = np.shape(data)[-1]
    out = []
    for a, b in zip(starts, stops):
        if ev[a:b].any():
            out.append((int(max(0, a * w - m)), int(min(n, b * w + m_post))))
    merged: list[tuple[int, int]] = []
    for a, b in out:
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], int(max(merged[-1][1], b)))
        else:
            merged.append((int(a), int(b)))
    return merged
