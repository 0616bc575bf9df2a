import numpy as np
import pytest

from oma.logdec import log_decrement
from oma.synthetic import free_decay


def test_clean_free_decay_cabin():
    """Cabin pendulum of paper Sec. 4.1: ~0.2 Hz, 8 % damping; within 5 %."""
    x = free_decay(0.2, 0.08, sample_rate_hz=100.0, duration_s=120.0)
    r = log_decrement(x, 100.0)
    assert r.damping_ratio == pytest.approx(0.08, rel=0.05)
    fd = 0.2 * np.sqrt(1 - 0.08**2)
    assert r.frequency_hz == pytest.approx(fd, rel=0.01)
    assert r.peak_times_s.size >= 4
    assert np.all(np.diff(r.peak_amplitudes) < 0)


def test_noisy_decay_with_uncertainty():
    x = free_decay(0.2, 0.08, sample_rate_hz=100.0, duration_s=120.0, noise_std=0.01, seed=3)
    r = log_decrement(x, 100.0, band=(0.1, 0.3))
    assert r.damping_ratio == pytest.approx(0.08, rel=0.1)
    assert 0 < r.damping_std < 0.02 and 0 < r.frequency_std_hz < 0.01
    # The truth lies within 4 standard deviations.
    assert abs(r.damping_ratio - 0.08) < 4 * r.damping_std + 0.002


def test_light_damping_at_1khz():
    x = free_decay(2.0, 0.01, sample_rate_hz=1000.0, duration_s=60.0)
    r = log_decrement(x, 1000.0)
    assert r.damping_ratio == pytest.approx(0.01, rel=0.05)


def test_errors():
    with pytest.raises(ValueError, match="short"):
        log_decrement(np.ones(10), 100.0)
    with pytest.raises(ValueError, match="constant"):
        log_decrement(np.ones(1000), 100.0)
    with pytest.raises(ValueError, match="NaN"):
        log_decrement(np.full(1000, np.nan), 100.0)
    with pytest.raises(ValueError, match="Nyquist"):
        log_decrement(np.random.default_rng(0).standard_normal(1000), 100.0, band=(10, 60))
    with pytest.raises(ValueError, match="1-D"):
        log_decrement(np.zeros((2, 100)), 100.0)
