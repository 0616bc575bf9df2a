"""Covariance-driven SSI: exact correlations, masked streaming, known state-space poles, pole matching."""

import numpy as np
import pytest
from scipy import linalg, signal

from oma.modes import mac
from oma.ssi import correlation_matrices, match_poles, pole_clusters, ssi_cov
from oma.synthetic import modal_response

FS = 1000.0


def _brute_force(x, ok, max_lag, lead_range=None):
    """R_k from every pair whose two samples are valid (lead sample in lead_range), global valid mean removed."""
    mu = x[:, ok].mean(axis=1)
    y = x - mu[:, None]
    n = x.shape[1]
    lo, hi = lead_range or (0, n)
    out = np.zeros((max_lag + 1, x.shape[0], x.shape[0]))
    for k in range(max_lag + 1):
        t = np.arange(max(lo, k), hi)
        t = t[ok[t] & ok[t - k]]
        out[k] = y[:, t] @ y[:, t - k].T / t.size
    return out


def test_correlations_equal_the_pairwise_definition_with_gaps_exclusions_and_blocks():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((3, 2000)) + np.array([[9.81], [0.2], [-1.0]])  # offsets like gravity
    x[1, 500:530] = np.nan
    ok = np.all(np.isfinite(x), axis=0)
    ok[1200:1350] = False
    # small chunks: pairs straddle chunk and block boundaries
    c = correlation_matrices(x, FS, max_lag=7, exclude=[(1200, 1350)], n_blocks=3, chunk=97)
    ref = _brute_force(np.nan_to_num(x), ok, 7)
    np.testing.assert_allclose(c.values, ref, rtol=1e-9, atol=1e-12)
    assert c.used_fraction == pytest.approx(ok.mean())
    block_len = -(-2000 // 3)
    for b in range(3):
        ref_b = _brute_force(np.nan_to_num(x), ok, 7, (b * block_len, min(2000, (b + 1) * block_len)))
        np.testing.assert_allclose(c.block_values[b], ref_b, rtol=1e-9, atol=1e-12)


def test_reference_channels_are_columns():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((4, 3000))
    full = correlation_matrices(x, FS, max_lag=5)
    part = correlation_matrices(x, FS, max_lag=5, references=[2, 0])
    np.testing.assert_allclose(part.values, full.values[:, :, [2, 0]], rtol=1e-12)


def test_decimated_correlations_sample_the_band_limited_correlation():
    rec = modal_response([4.0, 9.0], [0.02, 0.03], np.array([[1.0, 0.5], [0.3, -1.0]]), sample_rate_hz=FS,
                         duration_s=300, noise_ratio=0.0, seed=3)
    # band-limited well inside the decimator's pass band (40 Hz at 1 kHz / 10), so nothing is filtered away
    x = signal.sosfiltfilt(signal.butter(8, 25.0, fs=FS, output="sos"), rec.data, axis=1)
    full = correlation_matrices(x, FS, max_lag=500)
    dec = correlation_matrices(x, FS, max_lag=50, decimate=10)
    assert dec.sample_rate_hz == FS / 10
    np.testing.assert_allclose(dec.values, full.values[::10][:51], atol=0.01 * np.abs(full.values[0]).max())


def _exact_correlations(A, C, Q, n_lags):
    """Output correlations of x_{k+1} = A x_k + w (cov Q), y = C x: R_k = C A^k Sigma C^T."""
    sigma = linalg.solve_discrete_lyapunov(A, Q)
    out, Ak = [], np.eye(A.shape[0])
    for _ in range(n_lags):
        out.append(C @ Ak @ sigma @ C.T)
        Ak = Ak @ A
    return np.array(out)


def test_poles_of_a_known_system_from_exact_correlations():
    """Three modes (one pair 2 % apart) from noise-free correlations: poles to 1e-6."""
    dt = 1 / 100.0
    freqs, zetas = np.array([5.0, 10.0, 10.2]), np.array([0.05, 0.03, 0.04])
    lam = -zetas * 2 * np.pi * freqs + 1j * 2 * np.pi * freqs * np.sqrt(1 - zetas**2)
    blocks = []
    for mu in np.exp(lam * dt):
        blocks.append(np.array([[mu.real, -mu.imag], [mu.imag, mu.real]]))
    A = linalg.block_diag(*blocks)
    rng = np.random.default_rng(4)
    C = rng.standard_normal((4, 6))
    R = _exact_correlations(A, C, np.eye(6), 41)
    poles = ssi_cov(R, block_rows=20, orders=[6], sample_rate_hz=100.0)
    order = np.argsort(poles.frequency_hz)
    np.testing.assert_allclose(poles.frequency_hz[order], freqs, rtol=1e-6)
    np.testing.assert_allclose(poles.damping_ratio[order], zetas, rtol=1e-5)


def test_no_pole_at_the_nyquist_frequency():
    """A negative real eigenvalue (an alternating state) is not a mode at fs/2 (seen: 1000/42 Hz, std 7e-15 Hz)."""
    dt = 1 / 100.0
    lam = -0.04 * 2 * np.pi * 10.0 + 1j * 2 * np.pi * 10.0 * np.sqrt(1 - 0.04**2)
    mu = np.exp(lam * dt)
    A = linalg.block_diag(np.array([[mu.real, -mu.imag], [mu.imag, mu.real]]), np.array([[-0.97]]))
    C = np.random.default_rng(5).standard_normal((3, 3))
    R = _exact_correlations(A, C, np.eye(3), 31)
    poles = ssi_cov(R, block_rows=15, orders=[3], sample_rate_hz=100.0)
    np.testing.assert_allclose(poles.frequency_hz, [10.0], rtol=1e-6)


def test_sdof_damping_from_a_record():
    """One 5 %-damped mode over 10 minutes: SSI-cov within 0.3 % and 10 %."""
    rec = modal_response([5.16], [0.0529], np.array([[1.0, 0.6, -0.4]]), sample_rate_hz=FS, duration_s=600,
                         noise_ratio=0.05, seed=7)
    c = correlation_matrices(rec.data, FS, max_lag=100, decimate=10)
    poles = ssi_cov(c, block_rows=40, orders=range(2, 31, 2))
    est = match_poles(poles, [5.1], np.array([[1.0, 0.6, -0.4]]))[0]
    assert est is not None and est.n_orders >= 10
    f_d = 5.16 * np.sqrt(1 - 0.0529**2)
    assert est.frequency_hz == pytest.approx(f_d, rel=0.003)
    assert est.damping_ratio == pytest.approx(0.0529, rel=0.10)
    assert mac(est.shape, np.array([1.0, 0.6, -0.4])) > 0.999


def test_close_peaks_take_their_own_poles_and_columns_are_found():
    """A 2 %-close pair with orthogonal shapes: each peak its pole; the diagram holds both columns."""
    shapes = np.array([[1.0, 1.0, 0.0, 0.5], [1.0, -1.0, 0.5, 0.0]])
    rec = modal_response([10.0, 10.2], [0.02, 0.02], shapes, sample_rate_hz=FS, duration_s=600,
                         noise_ratio=0.05, seed=8)
    c = correlation_matrices(rec.data, FS, max_lag=60, decimate=10)
    poles = ssi_cov(c, block_rows=30, orders=range(2, 41, 2))
    # both peaks given the same frequency: the shapes decide
    est = match_poles(poles, [10.1, 10.1], shapes)
    assert est[0] is not None and est[1] is not None
    assert est[0].frequency_hz == pytest.approx(10.0 * np.sqrt(1 - 0.02**2), rel=0.003)
    assert est[1].frequency_hz == pytest.approx(10.2 * np.sqrt(1 - 0.02**2), rel=0.003)
    assert not set(est[0].poles) & set(est[1].poles)
    cols = pole_clusters(poles, band=(5, 20))
    got = sorted(e.frequency_hz for e in cols)
    assert len(got) == 2 and got[0] == pytest.approx(9.998, rel=0.003) and got[1] == pytest.approx(10.198, rel=0.003)


def test_clear_errors():
    x = np.random.default_rng(0).standard_normal((2, 500))
    with pytest.raises(ValueError, match="too few valid sample pairs"):
        correlation_matrices(x, FS, max_lag=100)
    with pytest.raises(ValueError, match="no valid sample"):
        correlation_matrices(x, FS, max_lag=5, exclude=[(0, 500)])
    with pytest.raises(ValueError, match="references"):
        correlation_matrices(x, FS, max_lag=5, references=[3])
    with pytest.raises(ValueError, match="n_channels, n_samples"):
        correlation_matrices(x[0], FS, max_lag=5)
    c = correlation_matrices(x, FS, max_lag=5)
    with pytest.raises(ValueError, match="block rows"):
        ssi_cov(c, block_rows=4)
    with pytest.raises(ValueError, match="sample_rate_hz is required"):
        ssi_cov(c.values, block_rows=2)


def test_identify_with_ssi_on_the_standard_record(standard_record):
    """Harmonic lines stay out of the modes, the 2 %-close pair stays two modes, every mode takes its SSI poles
    (the 1.5 Hz one included: the default band spans the modes found)."""
    from oma.identify import identify_modes

    rec = standard_record
    res = identify_modes(rec.data, FS, channel_names=rec.channel_names, method="ssi-cov")
    truth = rec.truth
    assert len(res.modes) == len(truth)
    for m, t in zip(res.modes, truth):
        assert m.method.value == "ssi-cov"
        assert m.frequency_hz == pytest.approx(t.frequency_hz * np.sqrt(1 - t.damping_ratio**2), rel=0.005)
        assert m.damping_ratio == pytest.approx(t.damping_ratio, rel=0.15)
        assert mac(m.shape, t.shape) > 0.98
        assert np.isfinite(m.damping_std) and m.damping_std > 0
    assert any(abs(f.frequency_hz - 5.0) < 0.05 for f in res.forcing)
    assert not any(abs(m.frequency_hz - h) < 0.1 for m in res.modes for h in (5.0, 12.0))


@pytest.mark.slow
def test_jackknife_uncertainties_cover_the_errors():
    """The reported standard deviations are those of the estimate: on the roller-battery truth (10 min,
    3 seeds, 24 modes) the errors over the jackknife std have an RMS near 1 (measured 0.92 in frequency and
    0.93 in damping; the blocks' own std over sqrt(n) gave 1.27 and 1.28).

    Slow: the statement is about the spread over 24 modes, three records. By default the jackknife runs
    in test_identify_with_ssi_on_the_standard_record (a finite, positive damping std for every SSI mode)."""
    from oma.identify import identify_modes
    from oma.synthetic import ROLLER_BATTERY_DAMPING, ROLLER_BATTERY_FREQUENCIES_HZ, ROLLER_BATTERY_SHAPES

    zf, zz = [], []
    for seed in (1, 2, 3):
        rec = modal_response(ROLLER_BATTERY_FREQUENCIES_HZ, ROLLER_BATTERY_DAMPING, ROLLER_BATTERY_SHAPES,
                             sample_rate_hz=FS, duration_s=600, noise_ratio=0.05, seed=seed)
        res = identify_modes(rec.data, FS, band=(2, 60), exclude_transits=False, segment_length=8192,
                             method="ssi-cov", ssi_band=(2, 40))
        for m in res.modes:
            k = int(np.argmin(np.abs(np.asarray(ROLLER_BATTERY_FREQUENCIES_HZ) - m.frequency_hz)))
            f, z = ROLLER_BATTERY_FREQUENCIES_HZ[k], ROLLER_BATTERY_DAMPING[k]
            zf.append((m.frequency_hz - f * np.sqrt(1 - z * z)) / m.frequency_std_hz)
            zz.append((m.damping_ratio - z) / m.damping_std)
    rms_f, rms_z = np.sqrt(np.mean(np.square(zf))), np.sqrt(np.mean(np.square(zz)))
    assert len(zf) >= 21
    # the RMS of 24 standard normal values is 1 +- 0.14
    assert 0.6 < rms_f < 1.5 and 0.6 < rms_z < 1.5, (rms_f, rms_z)
