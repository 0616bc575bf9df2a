"""Logarithmic decrement of a free-decay record (the cabin's pendular mode, paper Sec. 4.1).

The record is band-passed around the mode (zero-phase Butterworth), the
extrema of the decay (positive and negative half-cycles) are located with
parabolic refinement, and ``ln |A_k| = c - sigma t_k`` is fitted by least
squares from the largest extremum until the amplitude drops below
``min_amplitude_ratio`` of it (or into the noise). The damped period comes
from the regression of the extremum times on their index (half periods).
``zeta = sigma / sqrt(sigma^2 + w_d^2)``; standard deviations follow from the
regression covariances (first-order propagation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from oma._extrema import half_cycle_extrema

__all__ = ["LogDecrementResult", "log_decrement"]


@dataclass(frozen=True)
class LogDecrementResult:
    """Log-decrement estimate.

    Attributes
    ----------
    frequency_hz : float
        Damped frequency (Hz).
    damping_ratio : float
        Viscous damping ratio (fraction).
    frequency_std_hz, damping_std : float
        Standard deviations from the fits.
    peak_times_s : ndarray
        Times of the extrema used (s from the start of the signal).
    peak_amplitudes : ndarray
        Their absolute amplitudes (unit of the signal).
    decay_rate : float
        Fitted sigma = zeta w_n (1/s).
    fit_residual_std : float
        Standard deviation of the ln-amplitude residuals.
    band_hz : (float, float)
        Band-pass used.
    """

    frequency_hz: float
    damping_ratio: float
    frequency_std_hz: float
    damping_std: float
    peak_times_s: np.ndarray
    peak_amplitudes: np.ndarray
    decay_rate: float
    fit_residual_std: float
    band_hz: tuple[float, float]

    def __post_init__(self) -> None:
        if self.peak_times_s.shape != self.peak_amplitudes.shape:
            raise ValueError("peak times and amplitudes must have the same shape")


def log_decrement(
    x: np.ndarray,
    sample_rate_hz: float,
    *,
    band: tuple[float, float] | None = None,
    min_amplitude_ratio: float = 0.05,
    skip_first: int = 1,
    max_peaks: int | None = None,
) -> LogDecrementResult:
    """Damping ratio and frequency of a free decay by the logarithmic decrement.

    Parameters
    ----------
    x : ndarray, shape (n_samples,)
        Free-decay record (any unit; e.g. the cabin's angular speed, rad/s).
    sample_rate_hz : float
    band : (float, float), optional
        Band-pass (Hz) around the mode; default ``[0.5 f0, 1.5 f0]`` around the
        spectral peak f0 of the record.
    min_amplitude_ratio : float
        Stop at the first extremum below this fraction of the largest one.
    skip_first : int
        Extrema skipped after the largest (the release transient).
    max_peaks : int, optional
        Use at most this many extrema.

    Returns
    -------
    LogDecrementResult

    Raises
    ------
    ValueError
        Too short or constant signal, band outside (0, Nyquist), fewer than 4
        usable extrema.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"log_decrement needs a 1-D signal, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("log_decrement: the signal has NaN/inf samples; cut the free-decay part first")
    if x.size < 32:
        raise ValueError(f"log_decrement: signal too short ({x.size} samples)")
    x = x - np.mean(x)
    if not np.any(x):
        raise ValueError("log_decrement: constant signal")
    fs = float(sample_rate_hz)
    nyq = fs / 2
    if band is None:
        nfft = 1 << int(np.ceil(np.log2(max(x.size, 1024) * 4)))
        spec = np.abs(np.fft.rfft(x * np.hanning(x.size), nfft))
        fr = np.fft.rfftfreq(nfft, 1 / fs)
        spec[fr < 2 * fs / x.size] = 0
        f0 = float(fr[np.argmax(spec)])
        band = (0.5 * f0, min(1.5 * f0, 0.9 * nyq))
    lo, hi = float(band[0]), float(band[1])
    if not (0 < lo < hi < nyq):
        raise ValueError(f"band {band} Hz must satisfy 0 < low < high < Nyquist = {nyq} Hz")
    sos = signal.butter(2, [lo, hi], btype="bandpass", fs=fs, output="sos")
    y = signal.sosfiltfilt(sos, x)
    tt, aa = half_cycle_extrema(y, fs)
    if aa.size < 4:
        raise ValueError(f"log_decrement: only {aa.size} half-cycles found in band {band} Hz")
    i0 = int(np.argmax(aa)) + skip_first
    below = np.nonzero(aa[i0:] < min_amplitude_ratio * aa.max())[0]
    i1 = i0 + int(below[0]) if below.size else aa.size
    if max_peaks is not None:
        i1 = min(i1, i0 + max_peaks)
    t = tt[i0:i1]
    a = aa[i0:i1]
    if t.size < 4:
        raise ValueError(
            f"log_decrement: only {t.size} extrema above {min_amplitude_ratio} of the largest; "
            "lower min_amplitude_ratio or give a longer decay"
        )
    (slope, c), cov = np.polyfit(t, np.log(a), 1, cov="unscaled")
    res = np.log(a) - (slope * t + c)
    dof = max(t.size - 2, 1)
    s2 = float(res @ res) / dof
    slope_std = float(np.sqrt(cov[0, 0] * s2))
    k = np.arange(t.size)
    (half, t0), cov_t = np.polyfit(k, t, 1, cov="unscaled")
    rt = t - (half * k + t0)
    half_std = float(np.sqrt(cov_t[0, 0] * float(rt @ rt) / dof))
    fd = 1.0 / (2 * half)
    fd_std = half_std / (2 * half**2)
    sigma = -slope
    wd = 2 * np.pi * fd
    r = np.hypot(sigma, wd)
    zeta = sigma / r
    # d zeta / d sigma = wd^2 / r^3 ; d zeta / d wd = -sigma wd / r^3
    z_std = float(np.hypot(wd**2 / r**3 * slope_std, sigma * wd / r**3 * 2 * np.pi * fd_std))
    return LogDecrementResult(
        frequency_hz=float(fd),
        damping_ratio=float(zeta),
        frequency_std_hz=float(fd_std),
        damping_std=z_std,
        peak_times_s=t,
        peak_amplitudes=a,
        decay_rate=float(sigma),
        fit_residual_std=float(np.sqrt(s2)),
        band_hz=(lo, hi),
    )
