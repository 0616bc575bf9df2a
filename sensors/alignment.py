"""Clock alignment: each logger's rate relative to a reference logger.

All loggers start on one beacon but their crystals differ (up to +-30 ppm),
so logger k's sample index is ``m = n (1 + delta_k)`` for reference index
``n`` (plus a constant that is *not* a clock error: the structure's own phase
between two points, which must be kept).  ``delta_k`` is estimated by
cross-correlating short windows of a common broadband quantity (the
acceleration magnitude, detrended) at several points along the record and
fitting a straight line to the lags; only its slope is used.  Resampling onto
the reference index uses linear interpolation at ``n (1 + delta_k)``; a
resampled sample is valid only if both neighbours are.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence

import numpy as np
from scipy import signal

MAX_PPM = 50.0


@dataclass(frozen=True)
class DriftEstimate:
    """Rate of one logger relative to the reference.

    ``ppm``: (rate_k / rate_ref - 1) * 1e6, i.e. logger k counts ``ppm`` more samples per million.
    ``offset_samples``: intercept of the lag fit (structural phase + beacon jitter; not applied).
    ``n_windows``: windows used; ``residual_samples``: rms residual of the lag fit.
    """

    ppm: float
    offset_samples: float
    n_windows: int
    residual_samples: float


@dataclass(frozen=True)
class Alignment:
    """Alignment of all loggers onto the reference's sample index.

    Attributes
    ----------
    reference : sensor id of the reference logger.
    method : ``"xcorr"`` (estimated), ``"skipped"`` (predicted walk below threshold: no correction),
        ``"none"`` (not requested), ``"given"`` (rates supplied by the caller, e.g. a crystal calibration).
    ppm : sensor id -> relative rate in ppm (0 for the reference and when skipped).
    predicted_walk_samples : max_ppm * 1e-6 * record length: the worst-case walk without correction.
    estimates : sensor id -> DriftEstimate (xcorr only).
    failed : sensor ids whose estimate failed (too few correlated windows); left uncorrected (ppm 0).
    """

    reference: int
    method: str
    ppm: Mapping[int, float]
    predicted_walk_samples: float
    estimates: Mapping[int, DriftEstimate] = field(default_factory=dict)
    failed: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.method not in ("xcorr", "skipped", "none", "given"):
            raise ValueError(f"unknown alignment method {self.method!r}")

    def to_dict(self) -> dict:
        return {
            "reference": self.reference,
            "method": self.method,
            "ppm": {str(k): float(v) for k, v in self.ppm.items()},
            "predicted_walk_samples": self.predicted_walk_samples,
            "failed": list(self.failed),
            "estimates": {str(k): {"ppm": e.ppm, "offset_samples": e.offset_samples, "n_windows": e.n_windows,
                                   "residual_samples": e.residual_samples} for k, e in self.estimates.items()},
        }


def _prep(x: np.ndarray) -> np.ndarray:
    """A window, mean removed, missing samples as 0 (they then add nothing to the correlation)."""
    x = np.asarray(x, dtype=np.float64)
    ok = np.isfinite(x)
    if not ok.any():
        return np.zeros_like(x)
    x = np.where(ok, x - np.mean(x[ok]), 0.0)
    return x


def estimate_drift(
    reference: np.ndarray,
    other: np.ndarray,
    *,
    first_reference: int = 0,
    first_other: int = 0,
    n_windows: int = 16,
    window: Optional[int] = None,
    max_ppm: float = MAX_PPM,
    max_offset: int = 50,
    min_correlation: float = 0.3,
    max_residual: float = 0.5,
    quiet: bool = True,
) -> Optional[DriftEstimate]:
    """Relative rate of ``other`` w.r.t. ``reference`` by windowed cross-correlation.

    Parameters
    ----------
    reference, other : (n,) (m,) float, a common broadband quantity on each logger's own
        sample index (e.g. |a|), NaN where missing; column 0 is sample ``first_*``.
    n_windows : number of windows spread over the common span.
    window : window length in samples (default: max(4096, 16 x the maximum lag), capped by the span).
    max_ppm : largest rate difference searched.
    max_offset : largest constant lag searched, samples (structural phase, start jitter).
    min_correlation : windows whose normalised correlation peak is below this are dropped.
    quiet : drop windows whose reference RMS exceeds 1.5 x the median (bursts such as transits).
    max_residual : the estimate is refused (None) if the lags scatter about the fitted line by
        more than this (rms, samples), or if the slope exceeds ``max_ppm``.

    Returns
    -------
    DriftEstimate, or None if fewer than 3 windows correlate or the fit is not credible.
    """
    ref = np.asarray(reference)
    oth = np.asarray(other)
    lo = max(first_reference, first_other)
    hi = min(first_reference + len(ref), first_other + len(oth))
    span = hi - lo
    if span < 64:
        return None
    max_lag = int(np.ceil(max_ppm * 1e-6 * hi)) + max_offset + 2
    if window is None:
        window = max(4096, 16 * max_lag)
    window = int(min(window, max(32, (span - 2 * max_lag) // max(1, n_windows))))
    if window < 32:
        return None
    starts = np.linspace(lo + max_lag, hi - max_lag - window, n_windows).astype(np.int64)
    starts = np.unique(starts[starts >= lo + max_lag])
    if quiet and len(starts) > 6:
        # non-stationary bursts (transits) change the two points' cross-correlation shape from
        # window to window; keep the quieter (stationary, ambient) windows of the reference
        rms = np.array([np.sqrt(np.nanmean(_prep(ref[s - first_reference : s - first_reference + window]) ** 2))
                        for s in starts])
        keep = rms <= 1.5 * np.median(rms)
        if keep.sum() >= 4:
            starts = starts[keep]
    # 1. normalised cross-correlation of every window over the whole lag range
    centres, curves = [], []
    for s in starts:
        r = _prep(ref[s - first_reference : s - first_reference + window])
        o0 = s - max_lag - first_other
        if o0 < 0:
            continue
        o = _prep(oth[o0 : o0 + window + 2 * max_lag])
        if len(o) < window + 2 * max_lag or len(r) < window:
            continue
        er = float(r @ r)
        if er <= 0:
            continue
        c = signal.correlate(o, r, mode="valid", method="fft")  # c[i]: lag i - max_lag
        csum = np.concatenate(([0.0], np.cumsum(o * o)))
        eo = csum[window:] - csum[:-window]
        with np.errstate(invalid="ignore", divide="ignore"):
            rho = c / np.sqrt(er * np.maximum(eo, 1e-300))
        centres.append(s + window / 2)
        curves.append(np.nan_to_num(rho))
    if len(curves) < 3:
        return None
    # 2. the drift moves the whole cross-correlation curve; the structure's own phase between
    # the two points (several lobes for modal, narrow-band responses) stays.  So each window's
    # curve is compared with the curve of the best-correlated window: the shift that best
    # overlays them is the clock walk between the two windows, whatever the lobe pattern.
    peaks = np.array([float(np.max(np.abs(cv))) for cv in curves])
    k0 = int(np.argmax(peaks))
    if not peaks[k0] >= min_correlation:
        return None
    ref_curve = curves[k0] - np.mean(curves[k0])
    L = len(ref_curve)
    lags = np.full(len(curves), np.nan)
    weights = np.zeros(len(curves))
    for k, cv in enumerate(curves):
        if peaks[k] < min_correlation:
            continue
        cc = np.correlate(cv - np.mean(cv), ref_curve, mode="full")  # index L-1: zero shift
        norm = np.sqrt(np.sum((cv - np.mean(cv)) ** 2) * np.sum(ref_curve**2))
        if not norm > 0:
            continue
        cc = cc / norm
        lim = int(np.ceil(max_ppm * 1e-6 * abs(centres[k] - centres[k0]))) + 2
        a, b = max(0, L - 1 - lim), min(len(cc), L + lim)
        i = a + int(np.argmax(cc[a:b]))
        frac = 0.0
        if 0 < i < len(cc) - 1:
            y0, y1, y2 = cc[i - 1], cc[i], cc[i + 1]
            den = y0 - 2 * y1 + y2
            if den < 0:
                frac = float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))
        lags[k] = (i - (L - 1)) + frac
        weights[k] = max(float(cc[i]), 1e-3) * peaks[k]
    # absolute offset (structural phase + start jitter), for information only
    i_peak = int(np.argmax(np.abs(curves[k0])))
    offset0 = float(i_peak - max_lag)
    ok = np.isfinite(lags)
    if ok.sum() < 3:
        return None
    pos_a, lag_a, w_a = np.array(centres)[ok], lags[ok], weights[ok]
    slope, icpt = _robust_line(pos_a, lag_a, w_a)
    res = lag_a - (slope * pos_a + icpt)
    rms = float(np.sqrt(np.mean(res**2)))
    if abs(slope) * 1e6 > max_ppm or rms > max_residual:
        return None
    # intercept at sample 0: the best window's peak lag, walked back to the start
    offset = offset0 - slope * centres[k0]
    return DriftEstimate(ppm=float(slope * 1e6), offset_samples=float(offset), n_windows=int(ok.sum()),
                         residual_samples=rms)


def _robust_line(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """Weighted least squares line with one pass of outlier rejection (lag jumps to a wrong peak)."""
    keep = np.ones(len(x), dtype=bool)
    for _ in range(3):
        p = np.polyfit(x[keep], y[keep], 1, w=w[keep])
        res = y - np.polyval(p, x)
        mad = np.median(np.abs(res[keep])) + 1e-3
        new = np.abs(res) < max(1.0, 5 * 1.4826 * mad)
        if new.sum() < 3 or (new == keep).all():
            break
        keep = new
    return float(p[0]), float(p[1])


def clock_map(first: int, delta: float, target_first: int, n_target: int, m: int):
    """Map reference samples onto a logger's columns: position ``n (1 + delta) - first``.

    Returns
    -------
    segments : list of (dst_start, dst_stop, src_start): on each, reference sample
        ``target_first + j`` lies between columns ``src_start + (j - dst_start)`` and the next one.
        Only destinations whose two neighbours are inside ``0..m-1`` are listed (the last
        column is allowed alone when ``frac == 0``).
    frac : (n_target,) float64 interpolation weight of the right neighbour.

    The integer part of the position changes only every 1/|delta| samples (~30 000 at 30 ppm),
    so the work is a few contiguous slices instead of gathers.
    """
    n = np.arange(target_first, target_first + n_target, dtype=np.float64)
    q = n * delta - first  # position = n + q
    k = np.floor(q)
    frac = q - k
    k = k.astype(np.int64)
    change = np.flatnonzero(k[1:] != k[:-1]) + 1 if n_target > 1 else np.empty(0, np.int64)
    bounds = np.concatenate(([0], change, [n_target]))
    segs = []
    for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        kk = int(k[a])
        src_a = target_first + a + kk
        # clip the segment to source columns 0..m-2 (both neighbours inside)
        lo = max(a, a - src_a)
        hi = min(b, a + (m - 1) - src_a)
        if hi > lo:
            segs.append((lo, hi, src_a + (lo - a)))
        # the very last column, usable alone when frac == 0
        j = a + (m - 1) - src_a
        if a <= j < b and frac[j] == 0.0:
            segs.append((j, j + 1, m - 1))
    return segs, frac


def resample_linear(x: np.ndarray, first: int, delta: float, target_first: int, n_target: int,
                    valid: Optional[np.ndarray] = None, extra: Sequence[np.ndarray] = ()) -> tuple:
    """Resample a logger's series onto the reference index.

    Parameters
    ----------
    x : (..., m) float series on the logger's own index, column 0 = sample ``first``; NaN where missing.
    delta : relative rate (ppm * 1e-6): reference sample n is at logger position ``n (1 + delta)``.
    target_first, n_target : reference samples ``target_first .. target_first + n_target - 1``.
    valid : (m,) bool (default: finite columns).
    extra : (m,) bool arrays (e.g. saturation flags) resampled as "either neighbour set".

    Returns
    -------
    (y (..., n_target), valid (n_target,)) -- NaN / False outside the record or next to a
    missing sample -- followed by one (n_target,) bool array per ``extra``.
    """
    x = np.asarray(x, dtype=np.float64)
    m = x.shape[-1]
    if valid is None:
        valid = np.isfinite(x).reshape(-1, m).all(axis=0) if m else np.zeros(0, dtype=bool)
    n_target = max(0, int(n_target))
    y = np.empty(x.shape[:-1] + (n_target,))  # every column not written below is set to NaN at the end
    ok = np.zeros(n_target, dtype=bool)
    ex = [np.zeros(n_target, dtype=bool) for _ in extra]
    if m == 0 or n_target == 0:
        y.fill(np.nan)
        return (y, ok, *ex)
    if delta == 0.0:
        segs, frac = [], None
        a, b = max(target_first, first), min(target_first + n_target, first + m)
        if b > a:
            segs = [(a - target_first, b - target_first, a - first)]
    else:
        segs, frac = clock_map(first, delta, target_first, n_target, m)
    for a, b, s0 in segs:
        L = b - a
        if frac is None or (L == 1 and s0 == m - 1):
            y[..., a:b] = x[..., s0 : s0 + L]
            ok[a:b] = valid[s0 : s0 + L]
            for e_out, e_in in zip(ex, extra):
                e_out[a:b] = e_in[s0 : s0 + L]
            continue
        f = frac[a:b]
        x0, x1 = x[..., s0 : s0 + L], x[..., s0 + 1 : s0 + 1 + L]
        y[..., a:b] = x0 + (x1 - x0) * f
        ok[a:b] = valid[s0 : s0 + L] & (valid[s0 + 1 : s0 + 1 + L] | (f == 0.0))
        for e_out, e_in in zip(ex, extra):
            e_out[a:b] = e_in[s0 : s0 + L] | (e_in[s0 + 1 : s0 + 1 + L] & (f > 0.0))
    y[..., ~ok] = np.nan
    return (y, ok, *ex)
