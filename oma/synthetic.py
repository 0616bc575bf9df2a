"""Synthetic multi-channel records with known modal truth (for tests and benchmarks).

Each mode is a viscously damped single-degree-of-freedom oscillator driven by
its own broadband (white, Gaussian) modal force. The modal acceleration is
obtained with the exact zero-order-hold discretisation of the continuous
transfer function ``s^2 / (s^2 + 2 zeta w s + w^2)`` (the poles map exactly to
``exp(s_k dt)``, so frequency and damping of the discrete response equal the
continuous truth), applied with :func:`scipy.signal.lfilter`. The channels are
the superposition ``a = Phi^T q''`` plus independent Gaussian sensor noise.
Optional sinusoidal forcing lines and transit-like bursts (the modal forces are
amplified for a few seconds, so the structure rings down afterwards as after a
cabin passage) can be added.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy import signal

from oma.modes import Method, Mode, ModeSet, normalise_shape

__all__ = ["SyntheticRecord", "HarmonicLine", "modal_response", "free_decay", "ROLLER_BATTERY_FREQUENCIES_HZ",
           "ROLLER_BATTERY_DAMPING", "ROLLER_BATTERY_SHAPES"]

#: A known truth shaped like the paper's roller battery, for tests and benchmarks: the eight lowest
#: frequencies of the battery (Hz, the model with the campaign's t_c and contact stiffnesses off by up to
#: 12 %), the damping ratios identified in the paper's Table 3, and the model's shapes at the ten battery
#: sensors S01..S10 (synthetic.dump, 4 decimals; written out so that oma/ needs no model).
#: Largest off-diagonal MAC 0.49 (modes 1 and 8), four modes within 13-16 Hz.
ROLLER_BATTERY_FREQUENCIES_HZ = (5.16, 8.00, 10.12, 13.23, 14.00, 15.30, 16.00, 23.92)
ROLLER_BATTERY_DAMPING = (0.0529, 0.0388, 0.0441, 0.0467, 0.0414, 0.0375, 0.0383, 0.0217)
ROLLER_BATTERY_SHAPES = np.array([
    [+0.3022, +0.3960, +0.4146, +0.3398, -0.1010, -0.2412, +0.3491, +0.3772, +0.3632, -0.0023],
    [-0.3579, -0.3760, +0.0751, +0.2581, +0.5357, +0.4459, -0.3670, +0.1666, -0.1002, +0.0043],
    [-0.3569, -0.2718, +0.4156, +0.4505, -0.2062, -0.3012, -0.3143, +0.4330, +0.0594, +0.0048],
    [+0.4458, -0.1185, -0.4992, +0.1657, +0.6517, -0.1770, +0.1636, -0.1667, -0.0016, +0.0006],
    [-0.4622, +0.5493, +0.1679, -0.4857, +0.3259, +0.2893, +0.0435, -0.1589, -0.0577, +0.0105],
    [+0.1827, -0.5216, +0.5678, -0.1934, -0.1801, +0.4883, -0.1695, +0.1872, +0.0089, -0.0009],
    [-0.0475, +0.2681, -0.3545, +0.4771, -0.5170, +0.5310, +0.1103, +0.0613, +0.0858, +0.0100],
    [+0.3316, +0.3228, +0.3204, +0.2981, +0.3357, +0.3016, +0.3272, +0.3093, +0.3182, +0.2944],
])
ROLLER_BATTERY_SHAPES.setflags(write=False)


@dataclass(frozen=True)
class HarmonicLine:
    """A sinusoidal forcing line added to a synthetic record.

    Attributes
    ----------
    frequency_hz : float
        Frequency (Hz).
    amplitude : float
        Amplitude of the sinusoid on the channel of largest shape component (m/s^2).
    shape : ndarray, shape (n_channels,)
        Unit-norm spatial distribution of the line over the channels.
    """

    frequency_hz: float
    amplitude: float
    shape: np.ndarray

    def __post_init__(self) -> None:
        if not (np.isfinite(self.frequency_hz) and self.frequency_hz > 0):
            raise ValueError(f"harmonic line frequency must be > 0 Hz, got {self.frequency_hz}")


@dataclass(frozen=True)
class SyntheticRecord:
    """A synthetic record and its truth.

    Attributes
    ----------
    data : ndarray, shape (n_channels, n_samples)
        Accelerations (m/s^2), time on the last axis.
    sample_rate_hz : float
        Sample rate (Hz).
    truth : ModeSet
        The true modes (natural frequency, damping ratio, unit-norm real shape);
        ``points`` are the channel names.
    harmonics : tuple of HarmonicLine
        The sinusoidal forcing lines that were added.
    transits : tuple of (int, int)
        Sample intervals ``[start, stop)`` of the transit-like bursts (the
        forcing interval, without the ring-down).
    channel_names : tuple of str
    """

    data: np.ndarray
    sample_rate_hz: float
    truth: ModeSet
    harmonics: tuple[HarmonicLine, ...] = ()
    transits: tuple[tuple[int, int], ...] = ()
    channel_names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if self.data.ndim != 2:
            raise ValueError(f"data must be (n_channels, n_samples), got shape {self.data.shape}")


def _sdof_acceleration_filter(frequency_hz: float, damping_ratio: float, dt: float):
    """ZOH-exact discrete filter (b, a) from modal force to modal acceleration."""
    w = 2 * np.pi * frequency_hz
    num = [1.0, 0.0, 0.0]
    den = [1.0, 2 * damping_ratio * w, w * w]
    b, a, _ = signal.cont2discrete((num, den), dt, method="zoh")
    return np.ravel(b), np.ravel(a)


def modal_response(
    frequencies_hz: Sequence[float] | np.ndarray,
    damping_ratios: Sequence[float] | np.ndarray,
    shapes: np.ndarray,
    *,
    sample_rate_hz: float = 1000.0,
    duration_s: float = 600.0,
    force_std: Sequence[float] | float = 1.0,
    noise_ratio: float = 0.05,
    harmonics: Sequence[tuple] = (),
    transits: Sequence[tuple[float, float, float]] = (),
    channel_names: Sequence[str] | None = None,
    seed: int | Sequence[int] | None = 0,
    dtype: type = np.float64,
) -> SyntheticRecord:
    """Generate an ambient-vibration record by exact modal superposition.

    Parameters
    ----------
    frequencies_hz : sequence of float, length n_modes
        Undamped natural frequencies (Hz), each below 0.45 * sample rate.
    damping_ratios : sequence of float, length n_modes
        Viscous damping ratios (fraction, 0.02 = 2 %).
    shapes : ndarray, shape (n_modes, n_channels)
        Mode shapes (any scale; the truth reports them unit-normalised).
    sample_rate_hz : float
        Sample rate (Hz).
    duration_s : float
        Record length (s).
    force_std : float or sequence of float
        Standard deviation of each mode's white modal force per sample
        (sets the modal acceleration level, m/s^2 at high frequency).
    noise_ratio : float
        Standard deviation of the independent Gaussian sensor noise of each
        channel as a fraction of that channel's structural RMS.
    harmonics : sequence of tuples
        ``(frequency_hz, amplitude)`` or ``(frequency_hz, amplitude, shape)``
        sinusoidal forcing lines (amplitude in m/s^2 on the largest component;
        without a shape a random unit shape is drawn).
    transits : sequence of (start_s, duration_s, gain)
        Transit-like bursts: the modal forces are multiplied by ``gain`` over
        ``[start_s, start_s + duration_s)``.
    channel_names : sequence of str, optional
        Default ``"ch00", "ch01", ...``.
    seed : int or None
        Seed of :func:`numpy.random.default_rng`.
    dtype : numpy dtype
        Dtype of the returned data (float64 or float32).

    Returns
    -------
    SyntheticRecord
    """
    f = np.asarray(frequencies_hz, dtype=float).ravel()
    z = np.asarray(damping_ratios, dtype=float).ravel()
    phi = np.atleast_2d(np.asarray(shapes, dtype=float))
    if f.size != z.size or phi.shape[0] != f.size:
        raise ValueError(
            f"{f.size} frequencies, {z.size} damping ratios and {phi.shape[0]} shapes: they must agree"
        )
    if sample_rate_hz <= 0 or duration_s <= 0:
        raise ValueError("sample_rate_hz and duration_s must be > 0")
    if np.any(f <= 0) or np.any(f >= 0.45 * sample_rate_hz):
        raise ValueError(f"frequencies must be in (0, 0.45 fs) = (0, {0.45 * sample_rate_hz}) Hz")
    if np.any(z <= 0) or np.any(z >= 1):
        raise ValueError("damping ratios must be in (0, 1)")
    n_modes, n_ch = phi.shape
    n = int(round(duration_s * sample_rate_hz))
    rng = np.random.default_rng(seed)
    dt = 1.0 / sample_rate_hz
    fstd = np.broadcast_to(np.asarray(force_std, dtype=float), (n_modes,))
    gain = np.ones(n)
    intervals = []
    for start_s, dur_s, g in transits:
        i0 = max(0, int(round(start_s * sample_rate_hz)))
        i1 = min(n, int(round((start_s + dur_s) * sample_rate_hz)))
        gain[i0:i1] = g
        intervals.append((i0, i1))
    q = np.empty((n_modes, n))
    for k in range(n_modes):
        b, a = _sdof_acceleration_filter(f[k], z[k], dt)
        force = rng.standard_normal(n) * fstd[k] * gain
        q[k] = signal.lfilter(b, a, force)
    data = phi.T @ q
    del q
    rms = np.sqrt(np.mean(data * data, axis=1))
    if noise_ratio > 0:
        data += rng.standard_normal((n_ch, n)) * (noise_ratio * rms)[:, None]
    lines = []
    t = np.arange(n) * dt
    for h in harmonics:
        fh, amp = float(h[0]), float(h[1])
        shp = np.asarray(h[2], dtype=float) if len(h) > 2 else rng.standard_normal(n_ch)
        shp = shp / np.max(np.abs(shp))
        data += amp * shp[:, None] * np.sin(2 * np.pi * fh * t + rng.uniform(0, 2 * np.pi))[None, :]
        lines.append(HarmonicLine(fh, amp, shp / np.linalg.norm(shp)))
    names = tuple(channel_names) if channel_names is not None else tuple(f"ch{i:02d}" for i in range(n_ch))
    if len(names) != n_ch:
        raise ValueError(f"{len(names)} channel names for {n_ch} channels")
    truth = ModeSet(
        tuple(
            Mode(float(f[k]), float(z[k]), normalise_shape(phi[k]), method=Method.TRUTH)
            for k in range(n_modes)
        ),
        names,
        "synthetic-truth",
    )
    return SyntheticRecord(np.ascontiguousarray(data, dtype=dtype), float(sample_rate_hz), truth, tuple(lines),
                           tuple(intervals), names)


def free_decay(
    frequency_hz: float,
    damping_ratio: float,
    *,
    sample_rate_hz: float = 100.0,
    duration_s: float = 60.0,
    amplitude: float = 1.0,
    start_s: float = 2.0,
    noise_std: float = 0.0,
    seed: int | None = 0,
) -> np.ndarray:
    """A free decay ``A exp(-zeta w t) cos(w_d t)`` released at ``start_s`` (zero before).

    Parameters
    ----------
    frequency_hz : float
        Undamped natural frequency (Hz).
    damping_ratio : float
        Damping ratio (fraction).
    sample_rate_hz, duration_s, amplitude, start_s : float
        Sampling (Hz), length (s), initial amplitude (any unit) and release time (s).
    noise_std : float
        Standard deviation of added white Gaussian noise (unit of ``amplitude``).

    Returns
    -------
    ndarray, shape (n_samples,)
    """
    if not (0 < damping_ratio < 1) or frequency_hz <= 0:
        raise ValueError("need frequency_hz > 0 and 0 < damping_ratio < 1")
    n = int(round(duration_s * sample_rate_hz))
    t = np.arange(n) / sample_rate_hz - start_s
    w = 2 * np.pi * frequency_hz
    wd = w * np.sqrt(1 - damping_ratio**2)
    x = np.where(t >= 0, amplitude * np.exp(-damping_ratio * w * np.clip(t, 0, None)) * np.cos(wd * t), 0.0)
    if noise_std > 0:
        x = x + np.random.default_rng(seed).standard_normal(n) * noise_std
    return x
