"""Detection of cabin transits on the battery sensors.

The paper identified the roller battery's modes on windows without vehicle
transits. Two detectors:

* :func:`detect_transits` (by level): a transit shows as a burst of vibration,
  many times the ambient level, followed by the structure's ring-down. Per
  channel, the standard deviation in short windows is compared with its
  median over the record; a window whose largest ratio over the channels
  exceeds ``threshold`` starts an event, which is extended on both sides
  while the ratio stays above ``release`` (this captures the ring-down), then
  padded by ``margin_s``.
* :func:`find_transits` (by period): what the manifest knows. Cabins pass
  every ``spacing / speed`` seconds and each crossing lasts ``span / speed``;
  a transit that raises the 2 s window RMS only 1.1-1.7 times above the
  ambient is invisible to a level threshold but not to a matched filter (the
  mean energy over one crossing) folded at the cabin period: the train is
  found by the median, over the periods, of the matched filter at each
  phase (robust to a few large events that are not transits), its period
  searched within the cable speed's uncertainty; each transit is then
  located within the cabins' timing jitter of where the train puts it.
  Both detectors run; their intervals are merged.
"""

from __future__ import annotations

import threading
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from oma.masks import runs
from oma.spectral import Array2D, _array_like

__all__ = ["detect_transits", "window_levels", "find_transits", "find_second_train", "find_cabin_transits",
           "mask_crossings", "merge_intervals", "column_nanmedian", "TransitSearch"]


def merge_intervals(intervals) -> tuple[tuple[int, int], ...]:
    """Sample intervals ``[start, stop)`` sorted, with overlapping or touching ones merged."""
    merged: list[tuple[int, int]] = []
    for a, b in sorted(intervals):
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], int(max(merged[-1][1], b)))
        else:
            merged.append((int(a), int(b)))
    return tuple(merged)


def window_levels(data: np.ndarray, sample_rate_hz: float, window_s: float = 2.0,
                  band_hz: tuple[float, float] | None = None) -> np.ndarray:
    """Per-channel standard deviation in consecutive windows, shape (n_channels, n_windows).

    Computed block by block (memory-mapped and lazy arrays are fine); windows
    holding a NaN or inf give NaN. With ``band_hz``, of the record band-passed
    there first (4th-order Butterworth, streamed): a strong steady line
    outside the band (the cable's wire pitch, 100 times the ambient) must not
    hide a transit's energy (measured: no train found at 0.6 sigma, against
    transits found one by one in the battery's band).
    """
    x = _array_like(data)
    if x.ndim == 1:
        x = x[None, :]
    w = max(1, int(round(window_s * sample_rate_hz)))
    n_win = x.shape[1] // w
    out = np.full((x.shape[0], n_win), np.nan)
    # blocks of about 2**20 values (8 MB): the filter, the masks and a lazy array's decoded block each hold one
    # (with 2**22, 0.2 GB were measured in this function on 10 channels); sosfilt carries its state across
    # blocks, so their size does not change the levels
    step = max(1, (1 << 20) // max(w * x.shape[0], 1))
    sos = zi = None
    if band_hz is not None:
        from scipy import signal

        lo, hi = band_hz
        hi = min(hi, 0.45 * sample_rate_hz)
        sos = signal.butter(4, [lo, hi], btype="bandpass", fs=sample_rate_hz, output="sos")
        zi = np.zeros((sos.shape[0], x.shape[0], 2))
    for k0 in range(0, n_win, step):
        k1 = min(n_win, k0 + step)
        blk = np.asarray(x[:, k0 * w : k1 * w], dtype=np.float64)
        if sos is not None:
            bad = ~np.isfinite(blk)
            if k0 == 0:
                # start from the first level (gravity), not from zero: no step response
                first = np.array([row[np.isfinite(row)][0] if np.isfinite(row).any() else 0.0 for row in blk])
                zi = signal.sosfilt_zi(sos)[:, None, :] * first[None, :, None]
            filt, zi = signal.sosfilt(sos, np.where(bad, 0.0, blk), axis=1, zi=zi)
            blk = np.where(bad, np.nan, filt)
        blk = blk.reshape(x.shape[0], k1 - k0, w)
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
    band_hz: tuple[float, float] | None = None,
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
    band_hz : (float, float), optional
        Levels of the record band-passed there (see :func:`window_levels`).

    Returns
    -------
    list of (int, int), merged and sorted; empty when no event.
    """
    if sample_rate_hz <= 0:
        raise ValueError("sample_rate_hz must be > 0")
    if not (threshold > release > 0):
        raise ValueError(f"need threshold > release > 0, got {threshold} and {release}")
    x = data if channels is None else np.asarray(data)[channels]
    lev = window_levels(x, sample_rate_hz, window_s, band_hz)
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
    # Grow each hot run over the adjacent warm windows: the warm runs that hold a hot window.
    ev = hot.copy()
    starts, stops = runs(warm)
    w = int(round(window_s * sample_rate_hz))
    m = int(round(margin_s * sample_rate_hz))
    m_post = m if post_margin_s is None else int(round(post_margin_s * sample_rate_hz))
    n = np.shape(data)[-1]
    out = []
    for a, b in zip(starts, stops):
        if ev[a:b].any():
            out.append((int(max(0, a * w - m)), int(min(n, b * w + m_post))))
    return list(merge_intervals(out))


@dataclass(frozen=True)
class TransitSearch:
    """The cabin transits of a record, found by level and by the cabin period.

    Attributes
    ----------
    intervals : tuple of (int, int)
        Sample intervals ``[start, stop)`` to leave out of the modal
        identification (merged, sorted): every transit of the train with its
        ring-down, and every large event.
    entries : tuple of int
        Onset (grip entry) sample of each transit of the train, in time order.
    confirmed : tuple of bool
        Per entry: its own matched-filter peak stands out (``snr`` above the
        threshold); the others are placed where the train puts them.
    snr : tuple of float
        Per entry: its matched-filter peak in robust standard deviations of
        the matched filter over the record.
    expected : int
        Transits the cabin period predicts within the record (0 without a period).
    period_s : float
        The train's period found in the record (s); NaN without a train.
    train_snr : float
        Median, over the periods, of the matched filter at the train's phase
        (robust standard deviations); NaN without a period.
    level_events : int
        Events found by the level detector.
    second_train : tuple of int
        Onsets of a second train of events at the cabin period (the other
        battery's cabins), left out too (:func:`find_cabin_transits`).
    note : str
        What was searched and what was found, in one sentence.
    """

    intervals: tuple[tuple[int, int], ...]
    entries: tuple[int, ...] = ()
    confirmed: tuple[bool, ...] = ()
    snr: tuple[float, ...] = ()
    expected: int = 0
    period_s: float = float("nan")
    train_snr: float = float("nan")
    level_events: int = 0
    second_train: tuple[int, ...] = ()
    note: str = ""

    @property
    def found(self) -> int:
        """Transits of the train individually confirmed."""
        return int(sum(self.confirmed))


def column_nanmedian(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """``np.nanmedian(x, axis=axis)``, the same numbers, without its per-column Python loop.

    numpy's nanmedian takes a masked-array path below 600 rows and calls a function per column above: the
    period search takes the medians of every phase of many candidate periods at once (measured: 80 s of
    157 s on 3 hours with numpy's, quadratic in the record). The values are sorted along ``axis`` (NaN
    last) and the middle valid value(s) averaged as both numpy paths do, ``(low + high) / 2``.

    Parameters
    ----------
    x : ndarray, any shape
    axis : int
        The axis the medians are taken along.

    Returns
    -------
    ndarray, ``x``'s shape without ``axis``: NaN where every value along it is.
    """
    x = np.moveaxis(np.asarray(x, dtype=float), axis, 0)
    s = np.sort(x, axis=0)  # NaN last
    k = np.count_nonzero(~np.isnan(x), axis=0)
    lo = np.maximum(k - 1, 0) // 2
    hi = np.minimum(k // 2, max(x.shape[0] - 1, 0))
    low = np.take_along_axis(s, lo[None], axis=0)[0]
    high = np.take_along_axis(s, hi[None], axis=0)[0]
    with np.errstate(invalid="ignore"):
        return np.where(k > 0, (low + high) / 2, np.nan)


_SHARED = threading.local()


@contextmanager
def _levels_shared():
    """Inside, :func:`_energy` computes the levels of one record, window and band once (a copy each time)."""
    outer = getattr(_SHARED, "memo", None)
    _SHARED.memo = {} if outer is None else outer
    try:
        yield
    finally:
        _SHARED.memo = outer


def _shared_window_levels(x, fs: float, window_s: float, band_hz: tuple[float, float] | None) -> np.ndarray:
    """:func:`window_levels`, computed once per (record, window, band) inside :func:`_levels_shared`: the
    second train's search reads the levels of the first's (the ignored windows are masked after), and the
    band-passed pass over the record was a sixth of the battery's identification (10 minutes, 10 channels)."""
    memo = getattr(_SHARED, "memo", None)
    if memo is None:
        return window_levels(x, fs, window_s, band_hz)
    key = (id(x), float(fs), float(window_s), None if band_hz is None else tuple(float(v) for v in band_hz))
    hit = memo.get(key)
    if hit is None or hit[0] is not x:  # the record itself is kept with its levels: its id is not reused
        hit = memo[key] = (x, window_levels(x, fs, window_s, band_hz))
    return hit[1].copy()


def _energy(data, fs: float, window_s: float, channels: list[int] | None,
            band_hz: tuple[float, float] | None = None, ignore=()) -> np.ndarray:
    """Mean over the channels of each window's energy over the channel's median window energy.

    Window standard deviations: the static mean (gravity) does not count.
    Windows overlapping an ``ignore`` interval (samples) are NaN.
    """
    x = data if channels is None else np.asarray(data)[channels]
    lev = _shared_window_levels(x, fs, window_s, band_hz)
    w = max(1, int(round(window_s * fs)))
    for a, b in ignore:
        lev[:, max(0, int(a) // w): -(-int(b) // w)] = np.nan
    # channel by channel: the levels are windows x channels (0.1 s windows: 17 MB for 10 channels over 6 h), and
    # whole-array squares, ratios and NaN masks held four copies; summed over the channels in their order, as
    # np.nanmean over axis 0 sums them, so the numbers are the same
    total = np.zeros(lev.shape[1])
    count = np.zeros(lev.shape[1], dtype=np.intp)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-missing windows and channels
        for row in lev:
            e = row**2
            med = np.nanmedian(e)
            r = e / (med if med > 0 else np.nan)
            ok = ~np.isnan(r)
            total += np.where(ok, r, 0.0)
            count += ok
        with np.errstate(invalid="ignore", divide="ignore"):
            return total / count


#: the cabin period is searched over its whole tolerance on this much of the record (s), then refined on
#: longer and longer parts of it (:func:`find_transits`); records up to this long are searched at once
PERIOD_SEARCH_S = 1800.0


def _period_scan(Z: np.ndarray, window_s: float, P_lo: float, P_hi: float, T_use: float,
                 period_s: float) -> tuple[float, float, float]:
    """(median matched-filter value, period s, phase s) of the best train in ``[P_lo, P_hi]`` on ``Z[:T_use]``.

    ``Z`` is the robust z-score of the crossing-long mean energy, one value per window (``window_s``, s).
    For each candidate period P, each phase on the window grid has the median over the train's
    ``T_use // P`` transits of Z at ``phase + j P``; the best phase of the best period wins (the first
    of equal ones, period by period in increasing order). Candidates are taken many at a time (their
    trains padded with NaN, which the medians leave out), the same numbers as one period at a time
    (a loop that took 0.8 s of a 10-minute dump's battery step).
    """
    best = (-np.inf, float(period_s), 0.0)
    n_use = min(Z.size, int(round(T_use / window_s)))
    # the drift over the record of one step in period stays within half a window
    step = window_s / (2.0 * max(T_use / period_s, 1.0))
    periods = [float(P) for P in np.arange(P_lo, P_hi + step, step) if int(T_use // P) >= 2]
    if not periods or n_use == 0:
        return best
    z = Z[:n_use]
    n_j = max(int(T_use // P) for P in periods)
    n_ph = max(len(np.arange(0.0, P, window_s)) for P in periods)
    # candidates per batch: half a million values at once (with their indices, masks and sorted copy about
    # 17 MB), whatever the record's length
    batch = max(1, (1 << 19) // (n_j * n_ph))
    j = np.arange(n_j)[None, :, None]
    k = np.arange(n_ph)[None, None, :]
    phase_k = k * window_s  # np.arange(0.0, P, window_s)[k]: the same numbers
    for c0 in range(0, len(periods), batch):
        chunk = periods[c0 : c0 + batch]
        P = np.array(chunk)[:, None, None]
        n_train = np.array([int(T_use // p) for p in chunk])[:, None, None]
        n_phase = np.array([len(np.arange(0.0, p, window_s)) for p in chunk])[:, None, None]
        # the windows of transit j at each phase, as the one-period loop computed them
        idx = np.round((phase_k + P * j) / window_s).astype(int)
        inside = (j < n_train) & (k < n_phase) & (idx < n_use)
        F = column_nanmedian(np.where(inside, z[np.minimum(idx, n_use - 1)], np.nan), axis=1)  # (candidates, phases)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(F).any(axis=1)
        for i in np.flatnonzero(ok):
            b = int(np.nanargmax(F[i]))
            if F[i, b] > best[0]:
                best = (float(F[i, b]), chunk[i], float(np.arange(0.0, chunk[i], window_s)[b]))
    return best


def find_transits(
    data: np.ndarray,
    sample_rate_hz: float,
    *,
    period_s: float | None = None,
    crossing_s: float | None = None,
    channels: list[int] | None = None,
    period_tolerance: float = 0.03,
    jitter_s: float = 0.8,
    window_s: float = 0.1,
    train_threshold: float = 3.0,
    transit_threshold: float = 4.0,
    pre_s: float = 0.5,
    post_s: float = 2.0,
    level_options: dict | None = None,
    band_hz: tuple[float, float] | None = None,
    ignore: Sequence[tuple[int, int]] = (),
    by_level: bool = True,
) -> TransitSearch:
    """The cabin transits of a record, using the cabin period and crossing time when known.

    Parameters
    ----------
    data : ndarray, shape (n_channels, n_samples)
        Battery accelerations (m/s^2), time last; NaN marks missing samples;
        the static mean (gravity) may stay in (the window levels are standard
        deviations).
    sample_rate_hz : float
    period_s : float, optional
        Time between two cabins (s): ``cabin spacing / cable speed`` from the
        manifest. Without it only the level detector runs.
    crossing_s : float, optional
        Time a grip takes to cross the battery's span (s): ``span / speed``.
    channels : list of int, optional
        Rows to use; default all.
    period_tolerance : float
        The train's period is searched within ``period_s (1 +- tolerance)``
        (the cable runs within a few % of its nominal speed).
    jitter_s : float
        Each transit is looked for within this of where the train puts it
        (the cabins' timing jitter and the period's remaining error).
    window_s : float
        Resolution of the energy envelope (s).
    train_threshold, transit_threshold : float
        The train is accepted when its median matched-filter value stands
        ``train_threshold`` robust standard deviations out (measured: 1.0 on
        a record without transits, 5.4 with transits raising the 2 s RMS
        1.1-1.75 times); a transit is confirmed above ``transit_threshold``.
    pre_s, post_s : float
        Left out before each onset and after each crossing (s): the ring-down,
        3 time constants of a 5 Hz, 5 % mode.
    level_options : dict, optional
        Keywords of :func:`detect_transits` (defaults: 0.5 s windows, 0.5 s
        before, 2 s after).
    band_hz : (float, float), optional
        Both detectors look at the record band-passed there (Hz), e.g. the
        battery's modes: a strong steady line outside it cannot hide a transit.
    ignore : sequence of (int, int)
        Sample intervals the periodic detector does not look at (e.g. another
        train's transits); the record itself is not copied.
    by_level : bool
        Run the level detector too (its events join ``intervals``).

    Returns
    -------
    TransitSearch
    """
    fs = float(sample_rate_hz)
    if not fs > 0:
        raise ValueError(f"sample_rate_hz must be > 0, got {sample_rate_hz}")
    n = int(np.shape(data)[-1])
    opts = {"window_s": 0.5, "margin_s": 0.5, "post_margin_s": 2.0, "band_hz": band_hz, **(level_options or {})}
    level = detect_transits(data, fs, channels=channels, **opts) if by_level else []
    if not (period_s and crossing_s) or not (period_s > 0 and crossing_s > 0):
        return TransitSearch(tuple(level), level_events=len(level),
                             note=f"{len(level)} transit(s) found by level (no cabin period given)")
    expected_all = n / fs / period_s
    E = _energy(data, fs, window_s, channels, band_hz, ignore)
    L = max(1, int(round(crossing_s / window_s)))
    if E.size < L + 2 or expected_all < 2:
        return TransitSearch(tuple(level), expected=int(np.floor(expected_all)), level_events=len(level),
                             note=f"record shorter than two cabin periods: {len(level)} transit(s) found by level")
    valid = np.isfinite(E)
    Ez = np.where(valid, E, 0.0)
    cnt = np.convolve(valid.astype(float), np.ones(L), mode="valid")
    with np.errstate(invalid="ignore", divide="ignore"):
        M = np.convolve(Ez, np.ones(L), mode="valid") / cnt
    M[cnt < 0.8 * L] = np.nan
    good = np.isfinite(M)
    med = float(np.median(M[good]))
    mad = 1.4826 * float(np.median(np.abs(M[good] - med))) or 1e-12
    Z = (M - med) / mad
    T = M.size * window_s
    # Each candidate period costs a median over the record, and the step that keeps one step's drift within
    # half a window shrinks as the record grows: searched at once, hours cost the square of their length
    # (80 of 157 s at 3 h). The whole range is searched on the first PERIOD_SEARCH_S; each further stage
    # takes a record four times longer and searches around the previous stage's best as far as that stage
    # could not tell periods apart: a period error drifting the train by one crossing over the shorter record
    # (the matched filter is a crossing wide), plus a few steps.
    P_lo, P_hi = period_s * (1 - period_tolerance), period_s * (1 + period_tolerance)
    T_use = min(T, PERIOD_SEARCH_S)
    while True:
        best = _period_scan(Z, window_s, P_lo, P_hi, T_use, period_s)
        if T_use >= T or not np.isfinite(best[0]):
            break
        step = window_s / (2.0 * max(T_use / period_s, 1.0))
        half = float(crossing_s) * best[1] / T_use + 4 * step
        P_lo, P_hi = max(P_lo, best[1] - half), min(P_hi, best[1] + half)
        T_use = min(T, 4 * T_use)
    train_snr, P, phase = best
    if not train_snr >= train_threshold:
        return TransitSearch(tuple(level), expected=int(round(expected_all)), train_snr=train_snr,
                             level_events=len(level),
                             note=f"no train of transits at the cabin period ({period_s:.2f} s): median matched "
                                  f"filter {train_snr:.1f} sigma; {len(level)} event(s) found by level")

    def locate(P: float, phase: float) -> tuple[list[int], list[float]]:
        ks, zs = [], []
        j = int(np.floor(-phase / P))
        while phase + j * P < T:
            tj = phase + j * P
            lo = max(0, int(np.floor((tj - jitter_s) / window_s)))
            hi = min(M.size, int(np.ceil((tj + jitter_s) / window_s)) + 1)
            if hi > lo and np.isfinite(Z[lo:hi]).any():
                k = lo + int(np.nanargmax(Z[lo:hi]))
                ks.append(k)
                zs.append(float(Z[k]))
            j += 1
        return ks, zs

    ks, zs = locate(P, phase)
    ok = np.asarray(zs) >= transit_threshold
    if ok.sum() >= 3:
        # the period and phase refitted on the confirmed onsets, and the transits looked for again
        kk = np.asarray(ks, float)[ok] * window_s
        jj = np.round((kk - kk[0]) / P)
        P, phase0 = np.polyfit(jj, kk, 1)
        phase = float(np.mod(phase0, P))
        ks, zs = locate(float(P), phase)
    entries = [int(round(k * window_s * fs)) for k in ks]
    confirmed = [z >= transit_threshold for z in zs]
    pre, post = int(round(pre_s * fs)), int(round((crossing_s + post_s) * fs))
    # a transit placed on the train, not seen on its own, may be anywhere within the jitter
    wide = int(round(jitter_s * fs))
    intervals = sorted([(max(0, e - pre - (0 if c else wide)), min(n, e + post + (0 if c else wide)))
                        for e, c in zip(entries, confirmed)] + list(level))
    merged = merge_intervals(intervals)
    expected = len(entries)
    return TransitSearch(merged, tuple(entries), tuple(bool(c) for c in confirmed), tuple(zs), expected,
                         float(P), train_snr, len(level),
                         note=f"{sum(confirmed)} of {expected} expected transits confirmed one by one (train every "
                              f"{float(P):.3f} s, {train_snr:.1f} sigma; the rest placed on the train); "
                              f"{len(level)} event(s) by level")


def mask_crossings(data: np.ndarray, sample_rate_hz: float, entries, crossing_s: float, *, pre_s: float = 0.5,
                   post_s: float = 3.0) -> np.ndarray:
    """A float copy of ``data`` (n_channels, n_samples) with NaN from ``pre_s`` before each onset in ``entries``
    (samples) to ``post_s`` after its crossing (s)."""
    fs = float(sample_rate_hz)
    x = np.array(data, dtype=float, copy=True)
    pre, post = int(pre_s * fs), int((crossing_s + post_s) * fs)
    for e in entries:
        x[:, max(0, int(e) - pre): int(e) + post] = np.nan
    return x


def find_second_train(data: np.ndarray, sample_rate_hz: float, first: TransitSearch, *, period_s: float,
                      crossing_s: float, post_s: float = 3.0, **kw: Any) -> TransitSearch:
    """A second train of events at the cabin period, once ``first``'s transits are left out.

    The cabins crossing the tower's other battery repeat with the same period
    at another phase, with their own timing jitter (so they do not average
    out at this battery's grip entries); their load reaches this battery
    through the hoisting frame. ``data`` is not modified.

    Returns
    -------
    TransitSearch
        Its ``entries`` are the second train's onsets (empty when there is none);
        the level detector is not run again.
    """
    fs = float(sample_rate_hz)
    # only the first train's own crossings: the level detector's intervals may hold the second train's events
    pre, post = int(0.5 * fs), int((crossing_s + post_s) * fs)
    own = [(max(0, int(e) - pre), int(e) + post) for e in first.entries]
    return find_transits(data, fs, period_s=period_s, crossing_s=crossing_s, ignore=own, by_level=False, **kw)


def _is_tail(first: TransitSearch, second: TransitSearch, fs: float, crossing_s: float, post_s: float) -> bool:
    """The second train is the first's own ring-down where the mask ends: right after it, and far weaker.

    Measured on the sample dump: 'events' 5.0 s after each onset, just past the 5.3 s mask, at 0.5 % of the
    first train's matched filter; the other battery's cabins came 8.0-8.8 s after them.
    """
    own = np.asarray(first.entries)
    if own.size == 0 or not second.entries:
        return False
    delays = [(e - own[own <= e].max()) / fs for e in second.entries if np.any(own <= e)]
    if not delays:
        return False
    d = float(np.median(delays))
    end = crossing_s + post_s
    weak = second.train_snr < 0.05 * first.train_snr
    return bool(end - 1.0 <= d <= end + 1.5 and weak)


def find_cabin_transits(data: Array2D, sample_rate_hz: float, *, period_s: float | None = None,
                        crossing_s: float | None = None, level_options: dict | None = None,
                        band_hz: tuple[float, float] | None = None) -> TransitSearch:
    """This battery's transits (:func:`find_transits`) and, when there is one, a second train left out too.

    The second train (:func:`find_second_train`: the cabins on the tower's
    other battery) is kept when most of its events are confirmed one by one;
    its intervals join ``intervals`` and ``second_train`` holds its onsets.
    """
    with _levels_shared():
        search = find_transits(data, sample_rate_hz, period_s=period_s, crossing_s=crossing_s,
                               level_options=level_options, band_hz=band_hz)
        if not (search.entries and period_s and crossing_s):
            return search
        post_s = 3.0
        second = find_second_train(data, sample_rate_hz, search, period_s=period_s, crossing_s=crossing_s,
                                   band_hz=band_hz, post_s=post_s)
    if second.found < max(3, len(second.entries) // 2) or _is_tail(search, second, sample_rate_hz, crossing_s,
                                                                    post_s):
        return search
    return replace(search, intervals=merge_intervals(list(search.intervals) + list(second.intervals)),
                   second_train=second.entries,
                   note=search.note + f"; a second train ({second.found} events every {second.period_s:.3f} s, "
                                      f"{second.train_snr:.1f} sigma) left out too")
