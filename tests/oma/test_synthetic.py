import numpy as np
import pytest
from scipy import signal

from oma.synthetic import _sdof_acceleration_filter, free_decay, modal_response


def test_discrete_poles_are_exact():
    f, z, dt = 3.0, 0.02, 1e-3
    b, a = _sdof_acceleration_filter(f, z, dt)
    w = 2 * np.pi * f
    s = -z * w + 1j * w * np.sqrt(1 - z**2)
    poles = np.roots(a)
    assert np.min(np.abs(poles - np.exp(s * dt))) < 1e-12


def test_psd_shape_matches_sdof():
    rec = modal_response([5.0], [0.02], [[1.0]], sample_rate_hz=200.0, duration_s=2000, noise_ratio=0.0, seed=1)
    f, p = signal.welch(rec.data[0], 200.0, nperseg=4096)
    w = 2 * np.pi * f
    w0 = 2 * np.pi * 5.0
    h2 = w**4 / ((w0**2 - w**2) ** 2 + (2 * 0.02 * w0 * w) ** 2)
    sel = (f > 2) & (f < 10)
    ratio = p[sel] / h2[sel]
    # Flat ratio = exact SDOF shape (Welch scatter ~ 10 % with ~100 averages, leakage at the peak).
    assert np.std(np.log(ratio)) < 0.2


def test_shapes_truth_and_options():
    rec = modal_response([2.0, 4.0], [0.01, 0.02], [[1, 2, 3], [3, -1, 0]], duration_s=60,
                         harmonics=[(7.0, 0.5)], transits=[(10.0, 2.0, 10.0)], channel_names=["a", "b", "c"])
    assert rec.data.shape == (3, 60000)
    assert rec.truth.points == ("a", "b", "c")
    np.testing.assert_allclose(np.linalg.norm(rec.truth.shapes, axis=1), 1.0)
    assert rec.transits == ((10000, 12000),)
    assert rec.harmonics[0].frequency_hz == 7.0
    with pytest.raises(ValueError):
        modal_response([2.0], [0.01, 0.02], [[1.0]])
    with pytest.raises(ValueError):
        modal_response([600.0], [0.01], [[1.0]])


def test_fast_enough_20min_14ch():
    import time

    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    rec = modal_response(np.linspace(1, 20, 8), np.full(8, 0.015), rng.standard_normal((8, 14)), duration_s=1200,
                         dtype=np.float32)
    assert time.perf_counter() - t0 < 10.0
    assert rec.data.dtype == np.float32


def test_free_decay():
    x = free_decay(1.0, 0.05, sample_rate_hz=100.0, duration_s=10.0, start_s=1.0)
    assert np.all(x[:100] == 0) and x[100] == pytest.approx(1.0)
