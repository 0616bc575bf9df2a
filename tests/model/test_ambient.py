"""Ambient response: exactness against a direct discrete simulation, spectra at the model modes."""

import numpy as np
import pytest
from scipy.signal import cont2discrete, dlsim, welch

from model import RollerBatteryModel, compute_modes
from model.ambient import ROLLER_INPUTS, simulate_ambient

LOCS = [("S01", ("P1", "A1"), 0.5), ("S07", ("A1",), None), ("S10", "C")]


def test_matches_direct_state_space_simulation():
    model = RollerBatteryModel()
    fs = 11.57
    res = simulate_ambient(model, LOCS, n_samples=3000, sample_rate=fs, seed=3, block=1000,
                           return_forces=True)
    M, K, C = model.M, model.K, model.C
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    R = model.normal_rows(model.layout)
    rows = np.array([0.5 * (R[0] + R[8]), R[8], R[14]])
    F = R[:8].T
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ C]])
    B = np.vstack([np.zeros((n, 8)), Mi @ F])
    Cy = rows @ np.hstack([-Mi @ K, -Mi @ C])
    Dy = rows @ Mi @ F
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, Cy, Dy), 1 / fs, method="zoh")
    _, y, _ = dlsim((Ad, Bd, Cd, Dd, 1 / fs), res.forces.T)
    assert res.accelerations == pytest.approx(y.T, rel=1e-7, abs=1e-9 * np.max(np.abs(y)))


def test_spectrum_peaks_at_model_frequencies():
    modes = compute_modes()
    fs = 4.0
    res = simulate_ambient(None, [("S07", "A1")], n_samples=2**17, sample_rate=fs, seed=1)
    f, P = welch(res.accelerations[0], fs=fs, nperseg=4096)
    # the strongest peak below 0.35 is one of the model's first eight modes
    band = (f > 0.03) & (f < 0.35)
    fpk = f[band][np.argmax(P[band])]
    assert np.min(np.abs(modes.frequencies[:8] - fpk)) < 2 * (f[1] - f[0])


def test_errors_and_si():
    with pytest.raises(KeyError, match="Q9"):
        simulate_ambient(None, LOCS, n_samples=10, sample_rate=10.0, inputs=("Q9",))
    from model import Scales
    res = simulate_ambient(None, LOCS, n_samples=10, sample_rate=11.57, inputs=("theta_C", "v_tip"))
    acc, fs = res.to_si(Scales(4.13, 0.01157))
    assert fs == pytest.approx(1000.0)
    assert acc == pytest.approx(res.accelerations * 4.13 / 0.01157**2)


def test_forced_response_is_the_ambient_response_for_the_same_forces():
    from model.ambient import forced_response

    amb = simulate_ambient(None, LOCS, n_samples=4000, sample_rate=11.57, seed=5, block=1500, return_forces=True)
    got = forced_response(None, LOCS, amb.forces, sample_rate=11.57, inputs=ROLLER_INPUTS, block=999)
    np.testing.assert_allclose(got.accelerations, amb.accelerations, rtol=1e-10, atol=1e-14)
    with pytest.raises(ValueError, match="rows for 1 inputs"):
        forced_response(None, LOCS, amb.forces, sample_rate=11.57)


def test_tip_stiffness_is_the_cantilevers():
    """3 EI / L^3 of the nondimensional cantilever (EI = L = 1), stiffened a little by the battery and cable.

    The cabin's weight over it, 1.11e-4, is close to the quasi-static tip deflection of a transit (1.05e-4,
    model/transit.py): the cable carries a little of the weight to its ends."""
    from model import ModelParameters
    from model.ambient import tip_stiffness

    k = tip_stiffness()
    assert 3.0 < k < 3.1
    p = ModelParameters()
    assert p.M_cab * p.gravity / k == pytest.approx(1.05e-4, rel=0.1)
