"""Enhanced FDD: damping and frequency from the SDOF bell of each peak (paper, Sec. 4).

Procedure: (i) the SDOF bell is the set of contiguous lines around the peak,
within +-10 % of its frequency, whose singular vector (first or second,
whichever matches better) has MAC >= ``mac_threshold`` with the peak vector;
the bell takes that singular value itself, which is a power spectrum; (ii) the
inverse FFT of the bell is the SDOF auto-correlation function
``R(tau) ~ exp(-zeta w tau) cos(w_d tau)``; (iii) the damping is the slope of
the logarithm of its extrema (an exponential fit of the envelope), the damped
frequency comes from its zero crossings.

Two biases are handled:

* pyOMA2 takes the square root of the singular value before the inverse FFT;
  the square root of a resonance bell is wider than the bell, so the decay
  is faster and the damping comes out too high (``sqrt=True`` reproduces that
  variant, for comparison only).
* A Welch estimate with an N-sample window is the true spectrum convolved
  with the window's spectral window; in the lag domain the correlation is
  multiplied by the window's normalised autocorrelation ``w2(tau)`` (for
  Hann, 1 at 0 and 0 at N), which shortens the apparent decay. The extrema
  are divided by ``w2`` before the fit (``correct_window=True``), and the fit
  stops at ``max_lag_fraction * N`` where the circular wrap of the inverse FFT
  and the division would amplify noise.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np
import scipy.fft as sfft
from scipy import optimize, signal

from oma._extrema import half_cycle_extrema, zero_crossings
from oma.fdd import Peak, SingularSpectra, sdof_bell

__all__ = ["EfddResult", "efdd", "lag_window", "modal_filters"]


@dataclass(frozen=True)
class EfddResult:
    """EFDD estimate for one peak.

    Attributes
    ----------
    frequency_hz : float
        Damped natural frequency from the zero crossings (Hz).
    damping_ratio : float
        Viscous damping ratio (fraction); NaN if the fit failed.
    bell_lines : ndarray of int
        Lines (indices into the spectra) in the SDOF bell.
    bell_singular_index : ndarray of int
        Which singular value was used at each bell line.
    lags_s : ndarray
        Lags (s) of the correlation function returned.
    correlation : ndarray
        Normalised correlation function (window-corrected if requested).
    fit_lags_s, fit_log_amplitude : ndarray
        Extrema used in the envelope fit and ln of their amplitude.
    fit_slope : float
        Fitted slope of ln(envelope) (1/s), ``-zeta w_n``.
    n_extrema : int
        Extrema in the fit.
    shape : ndarray, shape (n_channels,), complex
        Bell-weighted mean shape (the peak vector rotated and averaged over
        the bell lines, weights = singular values).
    ok : bool
        False when there were too few extrema for a fit (fewer than 4).
    message : str
    bell : ndarray or None
        Power spectrum of the bell at ``bell_lines`` (unit^2/Hz).
    frequency_source : str
        ``"zero-crossings"`` of the correlation or ``"sdof-fit"`` of the bell
        (see :func:`efdd`, ``frequency_fit``).
    fit_damping_ratio : float
        Damping ratio of that SDOF fit (NaN without a fit); for comparison,
        ``damping_ratio`` stays the envelope's.
    """

    frequency_hz: float
    damping_ratio: float
    bell_lines: np.ndarray
    bell_singular_index: np.ndarray
    lags_s: np.ndarray
    correlation: np.ndarray
    fit_lags_s: np.ndarray
    fit_log_amplitude: np.ndarray
    fit_slope: float
    n_extrema: int
    shape: np.ndarray
    ok: bool
    message: str = ""
    bell: np.ndarray | None = None
    frequency_source: str = "zero-crossings"
    fit_damping_ratio: float = float("nan")


@lru_cache(maxsize=16)
def _lag_window_cached(window: str, n: int) -> np.ndarray:
    w = signal.get_window(window, n).astype(np.float64)
    spec = sfft.rfft(w, 2 * n)
    ac = sfft.irfft(np.abs(spec) ** 2, 2 * n)[:n]
    return ac / ac[0]


def lag_window(window: str, segment_length: int) -> np.ndarray:
    """Normalised autocorrelation of a Welch window, shape (segment_length,).

    ``w2[tau] = sum_n w[n] w[n + tau] / sum_n w[n]^2``: the factor by which the
    Welch estimate multiplies the true correlation function at lag ``tau``.
    """
    return _lag_window_cached(str(window), int(segment_length)).copy()


def _efdd_once(
    spectra: SingularSpectra,
    peak: Peak,
    *,
    mac_threshold: float = 0.8,
    bandwidth: float = 0.1,
    upper: float = 0.85,
    lower: float = 0.3,
    max_lag_fraction: float = 0.35,
    correct_window: bool = True,
    sqrt: bool = False,
    filter_vector: np.ndarray | None = None,
    subtract_floor: bool = True,
    floor_fraction: float = 0.08,
) -> EfddResult:
    """One EFDD pass with a fixed search range (see :func:`efdd`).

    Parameters
    ----------
    spectra : SingularSpectra
    peak : Peak
        From :func:`oma.fdd.pick_peaks` or :func:`oma.fdd.manual_peaks`.
    mac_threshold : float
        Smallest MAC with the peak vector of a line in the bell.
    bandwidth : float
        Relative half-width of the search range around the peak (0.1 = +-10 %).
    upper, lower : float
        The envelope fit uses the extrema whose (corrected, normalised)
        amplitude lies between ``lower`` and ``upper``: above ``upper`` the
        bell truncation distorts the start, below ``lower`` noise dominates.
    max_lag_fraction : float
        Largest lag of the fit as a fraction of the segment length.
    correct_window : bool
        Divide the correlation by the Welch window's lag window (see module doc).
    sqrt : bool
        Use the square root of the singular value (the pyOMA2 variant, biased).

    Returns
    -------
    EfddResult
    """
    n = spectra.segment_length
    fs = spectra.sample_rate_hz
    lines, which = sdof_bell(spectra, peak.line, peak.vector, mac_threshold=mac_threshold, bandwidth=bandwidth,
                             first_index=peak.singular_index)
    shape_lines, shape_which = lines, which
    if filter_vector is not None:
        # Decoupled bell: the power of the modal filter w (w^H u_j = delta_ij
        # over the neighbouring peaks' vectors u_j) at every line of the range.
        f = spectra.frequencies_hz
        f0 = f[peak.line]
        lines = np.nonzero((f >= f0 * (1 - bandwidth)) & (f <= f0 * (1 + bandwidth)))[0]
        w = np.asarray(filter_vector)
        proj = np.abs(np.einsum("fck,c->fk", np.conj(spectra.vectors[lines]), w)) ** 2
        bell = np.sum(spectra.values[lines] * proj, axis=1)
        which = np.argmax(proj, axis=1)
        if subtract_floor and bell.size >= 5:
            # The filter output has a floor (sensor noise amplified by the
            # pseudo-inverse, leakage of unpicked modes): a constant in the
            # bell is a spike at lag 0 of the correlation that steepens the
            # normalised envelope. Its level: the lower of the two 3-line
            # averages at the ends of the range (an SDOF tail at +-30 % of a
            # 5 % mode is ~2 % of the peak, so the bias of this is small).
            # Only a floor well above such a tail (> 8 % of the peak) is removed.
            floor = min(float(np.mean(bell[:3])), float(np.mean(bell[-3:])))
            if floor > floor_fraction * float(np.max(bell)):
                bell = np.clip(bell - floor, 0.0, None)
    else:
        bell = spectra.values[lines, which]
    power_bell = bell
    if sqrt:
        bell = np.sqrt(bell)
    full = np.zeros(n // 2 + 1)
    glines = lines + spectra.first_line
    keep = glines < full.size
    full[glines[keep]] = bell[keep]
    corr = sfft.irfft(full, n)
    corr = corr / corr[0] if corr[0] != 0 else corr
    n_lag = max(8, int(max_lag_fraction * n))
    if correct_window:
        corr = corr[:n_lag] / lag_window(spectra.window, n)[:n_lag]
    else:
        corr = corr[:n_lag]
    lags = np.arange(n_lag) / fs
    # Shape: peak vector, bell lines rotated onto it and weighted by their singular value.
    vecs = spectra.vectors[shape_lines, :, shape_which]
    ph = np.sum(np.conj(vecs) * peak.vector[None, :], axis=1)
    rot = vecs * np.exp(1j * np.angle(ph))[:, None]
    shape = np.sum(rot * spectra.values[shape_lines, shape_which][:, None], axis=0)
    shape = shape / np.linalg.norm(shape)

    # Zero crossings (linear interpolation) and the extremum of |R| between crossings.
    zc = zero_crossings(corr)
    tz = (zc + corr[zc] / (corr[zc] - corr[zc + 1])) / fs
    ext_t, ext_a = half_cycle_extrema(corr, fs, zc)
    empty = np.zeros(0)
    if ext_a.size:
        # Contiguous run from the first extremum under `upper` to the first under `lower`.
        start = int(np.argmax(ext_a <= upper)) if np.any(ext_a <= upper) else ext_a.size
        below = np.nonzero(ext_a[start:] < lower)[0]
        stop = start + int(below[0]) if below.size else ext_a.size
        sel = np.arange(start, stop)
    else:
        sel = np.zeros(0, dtype=int)
    if sel.size < 4:
        fd = peak.frequency_hz
        if tz.size >= 3:
            fd = 1.0 / (2 * np.polyfit(np.arange(tz.size), tz, 1)[0])
        return EfddResult(float(fd), float("nan"), lines, which, lags, corr, empty, empty, float("nan"),
                          int(sel.size), shape, False,
                          f"only {sel.size} extrema between {lower} and {upper} of the correlation envelope",
                          power_bell)
    t_fit = ext_t[sel]
    la = np.log(ext_a[sel])
    slope, _ = np.polyfit(t_fit, la, 1)
    # Damped frequency from the zero crossings spanning the fit range.
    zsel = (tz >= t_fit[0] - 1.0 / (2 * peak.frequency_hz)) & (tz <= t_fit[-1] + 1.0 / (2 * peak.frequency_hz))
    tzs = tz[zsel] if np.count_nonzero(zsel) >= 3 else tz
    half_period = np.polyfit(np.arange(tzs.size), tzs, 1)[0]
    fd = 1.0 / (2 * half_period)
    sigma = -slope
    wd = 2 * np.pi * fd
    zeta = sigma / np.hypot(sigma, wd)
    ok = bool(np.isfinite(zeta) and zeta > 0)
    return EfddResult(float(fd), float(zeta) if ok else float("nan"), lines, which, lags, corr, t_fit, la,
                      float(slope), int(sel.size), shape, ok, "" if ok else "non-decaying envelope", power_bell)


def efdd(
    spectra: SingularSpectra,
    peak: Peak,
    *,
    mac_threshold: float = 0.8,
    bandwidth: float = 0.1,
    adaptive_bandwidth: bool = True,
    max_bandwidth: float = 0.3,
    upper: float = 0.85,
    lower: float = 0.3,
    max_lag_fraction: float = 0.35,
    correct_window: bool = True,
    sqrt: bool = False,
    filter_vector: np.ndarray | None = None,
    frequency_fit: bool = True,
    min_fit_lines: int = 7,
) -> EfddResult:
    """EFDD frequency and damping of one peak.

    Parameters
    ----------
    spectra : SingularSpectra
    peak : Peak
        From :func:`oma.fdd.pick_peaks` or :func:`oma.fdd.manual_peaks`.
    mac_threshold : float
        Smallest MAC with the peak vector of a line in the bell.
    bandwidth : float
        Relative half-width of the search range around the peak (0.1 = +-10 %,
        the paper's choice).
    adaptive_bandwidth : bool
        Cutting the bell at +-10 % is only 5 half-power half-widths for a 2 %
        mode; the truncated tails bias its damping up (measured +22 % at 2 %).
        With this on, when the first estimate gives ``10 zeta > bandwidth``,
        the estimate is redone with ``bandwidth = min(10 zeta, max_bandwidth)``
        (the MAC threshold still stops the bell at a neighbouring mode).
    max_bandwidth : float
        Upper limit of the adapted range.
    upper, lower : float
        The envelope fit uses the extrema whose (corrected, normalised)
        amplitude lies between ``lower`` and ``upper``: above ``upper`` the
        bell truncation distorts the start, below ``lower`` noise dominates.
    max_lag_fraction : float
        Largest lag of the fit as a fraction of the segment length.
    correct_window : bool
        Divide the correlation by the Welch window's lag window (see module doc).
    sqrt : bool
        Use the square root of the singular value (the pyOMA2 variant, biased).
    filter_vector : ndarray, shape (n_channels,), optional
        Modal filter (:func:`modal_filters`): the bell is then ``w^H G w`` at
        every line of the range (the mode decoupled from its neighbours)
        instead of the MAC-selected singular value.
    frequency_fit : bool
        The zero crossings of a well-damped mode's correlation are measured
        early (the envelope falls from 0.85 to 0.3 in about 3 periods at 5 %),
        where the cut bell distorts them: measured -0.4 to -0.9 % at 5 Hz and
        5 % (20 min, 8192-16384 lines). With this on, when at least
        ``min_fit_lines`` contiguous lines lie above 0.3 of the bell maximum,
        the frequency is instead the damped frequency of an SDOF spectrum
        fitted to them (-0.1 to -0.3 % on the same records); the damping
        stays the envelope's.
    min_fit_lines : int
        Lines needed for the fit.

    Returns
    -------
    EfddResult
    """
    kw: dict[str, Any] = dict(mac_threshold=mac_threshold, upper=upper, lower=lower, max_lag_fraction=max_lag_fraction,
              correct_window=correct_window, sqrt=sqrt, filter_vector=filter_vector)
    r = _efdd_once(spectra, peak, bandwidth=bandwidth, **kw)
    if adaptive_bandwidth and r.ok and 10 * r.damping_ratio > bandwidth:
        wide = min(10 * r.damping_ratio, max_bandwidth)
        r2 = _efdd_once(spectra, peak, bandwidth=wide, **kw)
        if r2.ok:
            r = r2
    if frequency_fit and r.ok and r.bell is not None:
        fd, zf = _sdof_fit(spectra.frequencies_hz[r.bell_lines], r.bell, r.frequency_hz, r.damping_ratio,
                           min_lines=min_fit_lines)
        if np.isfinite(fd) and abs(fd / r.frequency_hz - 1) < 0.05:
            r = replace(r, frequency_hz=float(fd), frequency_source="sdof-fit", fit_damping_ratio=float(zf))
    return r


def _sdof_fit(f: np.ndarray, g: np.ndarray, f0: float, z0: float, *, min_lines: int = 7,
              level: float = 0.3) -> tuple[float, float]:
    """Damped frequency (Hz) and damping ratio of an SDOF acceleration spectrum fitted to the top of a bell.

    NaN, NaN with fewer than ``min_lines`` lines.

    ``S(f) = A f^4 / ((f_n^2 - f^2)^2 + (2 zeta f_n f)^2)`` is fitted in
    log scale to the contiguous lines above ``level`` times the maximum.
    """
    k = int(np.argmax(g))
    above = g >= level * g[k]
    lo, hi = k, k
    while lo > 0 and above[lo - 1]:
        lo -= 1
    while hi < g.size - 1 and above[hi + 1]:
        hi += 1
    ff, gg = f[lo : hi + 1], g[lo : hi + 1]
    if ff.size < min_lines or not np.all(gg > 0) or not (0 < z0 < 0.5):
        return float("nan"), float("nan")
    lg = np.log(gg)

    def resid(p: np.ndarray) -> np.ndarray:
        a, fn, z = p
        return a + 4 * np.log(ff) - np.log((fn**2 - ff**2) ** 2 + (2 * z * fn * ff) ** 2) - lg

    p0 = np.array([lg.max() + 2 * np.log(2 * z0 * f0**2) - 4 * np.log(f0), f0, z0])
    try:
        sol = optimize.least_squares(resid, p0, bounds=([-np.inf, 0.9 * f0, 1e-4], [np.inf, 1.1 * f0, 0.5]))
    except (ValueError, np.linalg.LinAlgError):
        return float("nan"), float("nan")
    if not sol.success:
        return float("nan"), float("nan")
    _, fn, z = sol.x
    return float(fn * np.sqrt(1 - z * z)), float(z)


def modal_filters(
    vectors: np.ndarray,
    frequencies_hz: np.ndarray,
    *,
    reach: float = 0.5,
    max_condition: float = 30.0,
) -> list[np.ndarray | None]:
    """Modal-filter vectors that decouple each peak from its neighbours.

    For peak ``j`` with the vectors ``u_i`` of the peaks within
    ``+-reach * f_j`` (at most ``n_channels`` of them, the nearest), the
    filter ``w_j`` is the conjugated row ``j`` of the pseudo-inverse of
    ``[u_i]``: ``w_j^H u_i = delta_ij``. The power ``w_j^H G(f) w_j`` is then
    the SDOF spectrum of mode ``j`` alone, even where neighbouring, well-damped
    modes overlap its bell and their shapes are not orthogonal (the singular
    value of FDD, orthogonal by construction, mixes them).

    Parameters
    ----------
    vectors : ndarray, shape (n_peaks, n_channels), complex
        Peak vectors (modes and forcing lines: a line's energy is removed too).
    frequencies_hz : ndarray, shape (n_peaks,)
    reach : float
        Relative half-width of the neighbourhood.
    max_condition : float
        Above this condition number of the local shape matrix the shapes are
        too collinear to separate: None (the MAC-selected bell is used).

    Returns
    -------
    list of ndarray (n_channels,) or None
        None for a peak without a neighbour (nothing to decouple) or an
        ill-conditioned neighbourhood.
    """
    v = np.asarray(vectors)
    fr = np.asarray(frequencies_hz, dtype=float)
    if v.ndim != 2 or v.shape[0] != fr.size:
        raise ValueError(f"vectors must be (n_peaks, n_channels) with one frequency each, got {v.shape} and {fr.shape}")
    m, n_ch = v.shape
    out: list[np.ndarray | None] = []
    for j in range(m):
        near = np.nonzero(np.abs(fr - fr[j]) <= reach * fr[j])[0]
        if near.size > n_ch:
            near = near[np.argsort(np.abs(fr[near] - fr[j]), kind="stable")[:n_ch]]
        if near.size < 2:
            out.append(None)
            continue
        u = v[near].T / np.linalg.norm(v[near], axis=1)[None, :]
        sv = np.linalg.svd(u, compute_uv=False)
        if not sv[-1] > 0 or sv[0] / sv[-1] > max_condition:
            out.append(None)
            continue
        pinv = np.linalg.pinv(u)
        out.append(np.conj(pinv[int(np.nonzero(near == j)[0][0])]))
    return out
