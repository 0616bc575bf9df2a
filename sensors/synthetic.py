"""Synthetic logger signals with known truth (tests, sample dumps, benchmarks).

Not measurements: a broadband "common excitation" made of random tones that
can be evaluated at any time, so loggers with different clock rates sample
the same physical signal.
"""

from __future__ import annotations

import numpy as np

from sensors.manifest import SensorPlacement
from sensors.orientation import body_up, nominal_rotation

G = 9.80665



def broadband(t: np.ndarray, seed: int = 0, n_tones: int = 40, f_lo: float = 2.0, f_hi: float = 120.0,
              amplitude: float = 0.5) -> np.ndarray:
    """A common broadband signal evaluated exactly at any times ``t`` (s): random tones."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(f_lo, f_hi, n_tones)
    ph = rng.uniform(0, 2 * np.pi, n_tones)
    a = amplitude / np.sqrt(n_tones) * rng.uniform(0.5, 1.5, n_tones)
    out = np.zeros_like(t, dtype=np.float64)
    for fi, pi, ai in zip(f, ph, a):
        out += ai * np.sin(2 * np.pi * fi * t + pi)
    return out


def tilted_rotation(axis_normal: str, axis_along: str, tilt_deg: float, about=(0.3, -0.5, 0.8)) -> np.ndarray:
    """A true sensor->body rotation: the nominal one tilted by ``tilt_deg`` about a sensor-frame axis."""
    R0 = nominal_rotation(axis_normal, axis_along)
    k = np.asarray(about, float)
    k /= np.linalg.norm(k)
    th = np.deg2rad(tilt_deg)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    Q = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K
    return R0 @ Q


def logger_signals(n: int, *, rotation: np.ndarray, inclination_deg: float = 0.0, ppm: float = 0.0,
                   rate: float = 1000.0, seed: int = 0, noise: float = 0.02, vib: float = 0.5,
                   common_seed: int = 123) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """acc (3, n) sensor frame, gyro (3, n), temperature (n,) for a logger whose clock runs ``ppm`` fast.

    True time of logger sample m is m / (rate (1 + ppm 1e-6)). The body-frame
    acceleration is ``+g up`` plus a common broadband vibration along the normal.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n) / (rate * (1 + ppm * 1e-6))
    a_body = np.outer(body_up(inclination_deg), np.full(n, G))
    a_body[0] += broadband(t, common_seed, amplitude=vib)
    acc = rotation.T @ a_body + noise * rng.standard_normal((3, n))
    gyro = 0.01 * rng.standard_normal((3, n))
    temp = 12.0 + 0.001 * np.arange(n) / rate
    return acc, gyro, temp


def small_placements(ids=(1, 2, 3)) -> list[SensorPlacement]:
    pls = {1: SensorPlacement(1, "battery", ("P1", "A1"), 0.5, "+x", "+y"),
           2: SensorPlacement(2, "battery", ("A1",), 0.0, "+z", "+x"),
           3: SensorPlacement(3, "tower", ("TOWER",), 0.0, "+z", "+x"),
           4: SensorPlacement(4, "cabin", ("G",), 0.0, "+y", "+x")}
    return [pls[i] for i in ids]


def random_counts(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(-3000, 3000, (7, n)).astype(np.int16)


def body_to_sensor(
    acc_body: np.ndarray,
    axis_normal: str,
    axis_along: str,
    *,
    inclination_deg: float = 0.0,
    tilt_deg: float = 0.0,
    tilt_about: tuple[float, float, float] = (0.3, -0.5, 0.8),
    add_gravity: bool = True,
) -> np.ndarray:
    """Turn body-frame accelerations (e.g. a model simulation) into what a logger records.

    Parameters
    ----------
    acc_body : (3, n) m/s^2 in body components (normal, along, lateral), without gravity.
    axis_normal, axis_along : the manifest's nominal mounting.
    inclination_deg : body inclination (phi_R for the battery), for the direction of gravity.
    tilt_deg, tilt_about : mounting error: the nominal mounting rotated by ``tilt_deg`` about
        ``tilt_about`` (sensor-frame axis).
    add_gravity : add the +g specific force along the upward vertical.

    Returns
    -------
    (3, n) m/s^2 in the sensor frame, ready for :func:`sensors.writer.write_card`.
    """
    acc_body = np.asarray(acc_body, dtype=np.float64)
    R = tilted_rotation(axis_normal, axis_along, tilt_deg, about=tilt_about)
    a = acc_body.copy()
    if add_gravity:
        a += G * body_up(inclination_deg)[:, None]
    return R.T @ a


def apply_clock_drift(x: np.ndarray, ppm: float) -> np.ndarray:
    """Resample a nominal-rate series (..., n) onto a logger clock running ``ppm`` fast
    (logger sample m is at nominal position m / (1 + ppm 1e-6)), by linear interpolation."""
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[-1]
    pos = np.arange(n) / (1 + ppm * 1e-6)
    flat = x.reshape(-1, n)
    out = np.stack([np.interp(pos, np.arange(n), row) for row in flat])
    return out.reshape(x.shape)
