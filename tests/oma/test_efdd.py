import numpy as np
import pytest

from oma.efdd import efdd, lag_window
from oma.fdd import pick_peaks, singular_spectra
from oma.identify import identify_modes
from oma.modes import compare_modes
from oma.spectral import spectral_matrix
from oma.synthetic import modal_response

FS = 1000.0


def test_lag_window_hann():
    w2 = lag_window("hann", 1024)
    assert w2[0] == pytest.approx(1.0)
    assert np.all(np.diff(w2) <= 1e-12)
    # Hann lag window at N/2: (2 + cos(pi)) / 3 * (1 - 1/2) + 3 sin(pi)/(4 pi) -> 1/6 for the continuous window.
    assert w2[512] == pytest.approx(1 / 6, abs=0.01)


@pytest.fixture(scope="module")
def separated():
    rng = np.random.default_rng(21)
    f = [2.0, 4.2, 8.0, 12.5, 20.0]
    z = [0.012, 0.015, 0.015, 0.01, 0.01]
    rec = modal_response(f, z, rng.standard_normal((5, 6)), duration_s=1200, seed=9)
    return f, z, rec


def test_no_sqrt_bias(separated):
    """The power bell gives unbiased damping; the square-root bell (pyOMA2) is biased upwards."""
    f, z, rec = separated
    sm = spectral_matrix(rec.data, FS)
    sp = singular_spectra(sm)
    peaks = pick_peaks(sp, band=(3.0, 25.0))
    ours, sq = [], []
    for p in peaks:
        i = int(np.argmin(np.abs(np.array(f) - p.frequency_hz)))
        assert abs(f[i] - p.frequency_hz) < 0.1
        ours.append(efdd(sp, p).damping_ratio / z[i])
        sq.append(efdd(sp, p, sqrt=True).damping_ratio / z[i])
    ours, sq = np.array(ours), np.array(sq)
    assert len(ours) == 4
    assert np.all(np.abs(ours - 1) < 0.15), ours
    # sqrt of a resonance bell is wider: damping overestimated by 40 % or more here.
    assert np.all(sq > 1.4), sq
    assert np.mean(np.abs(ours - 1)) < 0.25 * np.mean(np.abs(sq - 1))


def test_window_lag_correction(separated):
    """Without dividing out the Hann lag window, the damping is overestimated."""
    f, z, rec = separated
    sp = singular_spectra(spectral_matrix(rec.data, FS))
    p = min(pick_peaks(sp, band=(3.0, 25.0)), key=lambda p: abs(p.frequency_hz - 4.2))
    raw = efdd(sp, p, correct_window=False).damping_ratio / 0.015
    cor = efdd(sp, p).damping_ratio / 0.015
    assert raw > 1.15
    assert abs(cor - 1) < abs(raw - 1)


def test_damping_2_to_20_hz(separated):
    """identify_modes (with its decimated low-frequency pass) on 1-2 % modes at 2-20 Hz."""
    f, z, rec = separated
    res = identify_modes(rec.data, FS, band=(1.0, 25.0), method="efdd", min_mpc=0.8)
    pairs = compare_modes(rec.truth, res.modes, max_frequency_error=0.02)
    assert len(pairs) == len(f)
    for p in pairs:
        m = res.modes[p.index_b]
        assert abs(p.frequency_error_pct) < 0.5
        assert abs(m.damping_ratio / z[p.index_a] - 1) < 0.15, (f[p.index_a], m.damping_ratio)


@pytest.mark.slow
def test_damping_half_hz_60_min():
    """0.5 Hz at 2 % needs the deepest decimated pass (1 kHz, 60 minutes)."""
    rng = np.random.default_rng(5)
    f = [0.5, 1.2, 6.0]
    z = [0.02, 0.015, 0.01]
    rec = modal_response(f, z, rng.standard_normal((3, 6)), duration_s=3600, seed=4)
    res = identify_modes(rec.data, FS, band=(0.3, 10.0), method="efdd", min_mpc=0.8)
    pairs = compare_modes(rec.truth, res.modes, max_frequency_error=0.02)
    assert len(pairs) == 3
    for p in pairs:
        m = res.modes[p.index_b]
        assert abs(p.frequency_error_pct) < 0.5
        assert abs(m.damping_ratio / z[p.index_a] - 1) < 0.2, (f[p.index_a], m.damping_ratio)


@pytest.mark.slow
def test_adaptive_range_for_two_percent_mode():
    """+-10 % cuts a 2 % bell at 5 half-widths (damping biased up); the adapted range fixes it (4 records).

    Slow: a statement about the mean over four 30-minute records. By default the adapted range is the one
    identify_modes applies in test_damping_2_to_20_hz (five 1-1.5 % modes within 15 % in damping).
    """
    fixed, adapted = [], []
    for seed in (13, 14, 15, 16):
        rng = np.random.default_rng(2)
        rec = modal_response([5.3], [0.02], rng.standard_normal((1, 6)), duration_s=1800, seed=seed)
        sp = singular_spectra(spectral_matrix(rec.data, FS, band=(0, 20)))
        p = min(pick_peaks(sp, band=(3, 10)), key=lambda p: abs(p.frequency_hz - 5.3))
        fixed.append(efdd(sp, p, adaptive_bandwidth=False).damping_ratio / 0.02)
        adapted.append(efdd(sp, p).damping_ratio / 0.02)
    # Measured: fixed +-10 % gives 1.08-1.28 x the truth, adapted 0.99-1.05 x.
    assert np.mean(fixed) > 1.1
    assert abs(np.mean(adapted) - 1) < 0.06
    assert np.all(np.abs(np.array(adapted) - 1) < 0.1)
