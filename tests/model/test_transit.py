"""Transit simulation: grip kinematics, statics, energy, pendulum, paper magnitudes."""

import math

import numpy as np
import pytest
import scipy.linalg as sla

from model import ModelParameters, RollerBatteryModel
from model.transit import (
    TransitSimulator,
    grip_profile,
    linearise_with_cabin,
    paper_comparison,
    pendulum_period,
    simulate_transits,
    static_cabin_equilibrium,
)


@pytest.fixture(scope="module")
def one_transit():
    # the paper's case: uphill, V_c = 0.014, 1 kHz output with t_c = 0.01157 s
    return simulate_transits(sample_rate=11.57, tail=60.0)


def test_grip_profile_shape():
    p = ModelParameters()
    x = np.linspace(-0.1, 0.6, 70001)
    h = grip_profile(p, x)
    assert h.max() == pytest.approx(p.h_g2, abs=1e-12)
    assert np.all(h[(x <= 0) | (x >= p.l_g)] == 0)
    # plateau of length l_g2, symmetric ramps, slope tan(theta_0) at the foot
    plateau = x[np.isclose(h, p.h_g2, atol=1e-12, rtol=0)]
    assert plateau.max() - plateau.min() == pytest.approx(p.l_g2, abs=2e-5)
    assert grip_profile(p, np.array([0.1]))[0] == pytest.approx(grip_profile(p, np.array([p.l_g - 0.1]))[0])
    eps = 1e-7
    assert grip_profile(p, np.array([eps]))[0] / eps == pytest.approx(math.tan(p.theta_0), rel=1e-5)
    # continuous (no jumps larger than the slope allows)
    assert np.max(np.abs(np.diff(h))) < 1.5 * math.tan(p.theta_0) * (x[1] - x[0])  # continuous


def test_static_string_under_cabin_weight_without_rollers():
    # K_i = 0: the cable is a string with a point load M g cos(phi) at the grip;
    # linear elements are exact at the nodes: w = -P a (L - a) / (N0 L)
    p = ModelParameters(K_contact=0.0)
    sim = TransitSimulator(p, speed=0.0)
    mesh = sim.model.mesh
    node = 6
    s = mesh.x[node]
    q = static_cabin_equilibrium(sim, s)
    lay = sim.model.layout_cabin
    P = p.M_cab * p.gravity * math.cos(p.phi_R)
    a = mesh.x[0] - s
    L = mesh.x[0] - mesh.x[-1]
    X = np.r_[0.0, q[lay.cable], 0.0]
    xa = mesh.x[0] - mesh.x
    expect = np.where(xa <= a, -P * xa * (L - a) / (p.N0 * L), -P * a * (L - xa) / (p.N0 * L))
    assert X == pytest.approx(expect, rel=1e-9, abs=1e-15)
    assert q[lay.index("b_c")] == pytest.approx(p.M_cab * p.gravity / p.K_cab, rel=1e-12)
    assert q[lay.index("theta_cab")] == pytest.approx(0.0, abs=1e-12)


def test_static_battery_shares_load_equally_and_beam_carries_it():
    # the balancers are statically determinate: in the linear static state all
    # eight contact forces are equal, and their sum bends the beam (tip stiffness 3 EI / L^3)
    p = ModelParameters()
    sim = TransitSimulator(p, speed=0.0)
    q = static_cabin_equilibrium(sim, 0.2)
    lay = sim.model.layout_cabin
    m = sim.model
    # force of each contact spring on its roller along e2: -K_i Delta L_i (the cable pulls it
    # down), with the exact finite-rotation Delta L_i
    z = m.battery_map(lay) @ q
    dL = (m.kin.positions(z) - m.kin.positions(np.zeros(8)))[:8, 1] - q[lay.cable][m.mesh.roller_nodes - 1]
    forces = -np.asarray(p.K_contact) * dL
    # small rotations: the equal-force statement holds to first order
    assert np.ptp(forces) < 0.02 * np.max(np.abs(forces))
    v_tip = q[lay.beam] @ m.beam.tip
    # the contact forces push the battery along e2; the beam takes their vertical component
    assert v_tip == pytest.approx(forces.sum() * math.cos(p.phi_R) / 3.0, rel=0.01)
    # vertical (e2) balance of the cable: springs + supports carry the cabin's weight
    P = p.M_cab * p.gravity * math.cos(p.phi_R)
    X = q[lay.cable]
    supports = -p.N0 * (X[0] / m.mesh.lengths[0] + X[-1] / m.mesh.lengths[-1])
    assert -forces.sum() + supports - P == pytest.approx(0.0, abs=1e-10 * P)
    assert np.all(forces < 0)
    # the balancers equalise the forces, so the far rollers push the cable up and the
    # supports pull it down: the rollers carry slightly more than the weight
    assert P < -forces.sum() < 1.2 * P
    # the paper's -1.1e-4 is the whole weight on the beam: M g cos^2(phi) / 3 = 1.05e-4
    assert -P * math.cos(p.phi_R) / 3 == pytest.approx(-1.05e-4, abs=0.01e-4)


def test_energy_conserved_without_damping_and_forcing():
    p = ModelParameters()
    s = 0.4
    sim = TransitSimulator(p, speed=0.0, damping=False, grip=False, wire_force=0.0, s_entry=s)
    lay = sim.model.layout_cabin
    q0 = static_cabin_equilibrium(sim, s)
    v0 = np.zeros_like(q0)
    # finite rotations of the rollers and a swinging, bouncing cabin
    q0[[0, 3, 4, 6]] += [0.05, -0.04, 0.02, 0.005]
    q0[lay.index("theta_cab")] = 0.05
    v0[lay.index("b_c")] = 1e-3
    ts, Q, V, _ = sim.integrate(q0, v0, 0.0, 60.0, t_entry=0.0, step=0.05)
    E = np.array([sim.energy(Q[k], V[k], ts[k], s) for k in range(0, len(ts), 50)])
    # the trapezoidal rule conserves energy exactly for linear systems; the finite-rotation
    # terms leave a bounded O(h^2) oscillation
    assert np.ptp(E) < 2e-3 * (E.max() - sim.energy(static_cabin_equilibrium(sim, s), 0 * v0, 0, s))


def test_energy_conserved_without_cabin_nonlinear():
    sim = TransitSimulator(speed=0.0, damping=False, grip=False, wire_force=0.0)
    n = sim.model.layout.size
    q0 = np.zeros(n)
    q0[:7] = [0.08, -0.05, 0.03, 0.1, 0.02, -0.03, 0.01]
    ts, Q, V, _ = sim.integrate(q0, np.zeros(n), 0.0, 50.0, t_entry=None, step=0.05)
    E = np.array([sim.energy(Q[k], V[k], ts[k], None) for k in range(0, len(ts), 25)])
    assert np.ptp(E) < 1e-3 * E[0]


def test_pendulum_linear_vs_nonlinear_small_amplitude():
    p = ModelParameters()
    s = 0.0
    sim = TransitSimulator(p, speed=0.0, damping=False, grip=False, wire_force=0.0, s_entry=s)
    q_star, M, K = linearise_with_cabin(sim, s)
    w2, modes = sla.eigh(K, M)
    T_lin = 2 * math.pi / math.sqrt(w2[0])
    lay = sim.model.layout_cabin
    th = lay.index("theta_cab")
    # the lowest mode is the pendulum
    assert np.argmax(np.abs(modes[:, 0] * np.sqrt(np.diag(M)))) == th
    q0 = q_star.copy()
    q0[th] = 0.01
    # a large step is fine: the integrator is A-stable and the pendulum is slow
    ts, Q, _, _ = sim.integrate(q0, np.zeros_like(q0), 0.0, 1.25 * T_lin, t_entry=0.0, step=0.5)
    x = Q[:, th]
    up = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    down = np.nonzero((x[:-1] > 0) & (x[1:] <= 0))[0]
    def cross(i):
        return ts[i] - x[i] * (ts[i + 1] - ts[i]) / (x[i + 1] - x[i])
    T_nl = 2 * (cross(up[0]) - cross(down[0]))
    assert T_nl == pytest.approx(T_lin, rel=2e-3)
    # amplitude preserved (no numerical damping)
    assert np.max(x[len(x) // 2:]) == pytest.approx(0.01, rel=0.01)


def test_pendulum_period_against_paper():
    per = pendulum_period()
    assert per["rigid"] == pytest.approx(384.6)
    # elastic suspension: longer, never shorter, than the rigid pendulum
    assert per["elastic"] > per["rigid"]
    assert per["model"] == pytest.approx(per["elastic"], rel=1e-3)
    # the paper's 352.7 is not reproduced (documented in model.transit): we are 9 % longer
    assert per["model"] / per["paper_model"] - 1 == pytest.approx(0.093, abs=0.005)


def test_paper_magnitudes(one_transit):
    cmp = paper_comparison(one_transit)
    ours = {k: v[0] for k, v in cmp.items()}
    assert ours["max_abs_theta_A"] == pytest.approx(0.11, rel=0.05)
    assert ours["theta_B_over_theta_A"] == pytest.approx(0.34, abs=0.03)   # "66 % smaller"
    assert ours["max_abs_theta_C"] < 0.01
    # documented differences: the tip peak is ~55 % larger than the paper's -1.1e-4
    # (its quasi-static part is -1.05e-4), the mean elongation is the static M g / K_cab
    # (4.52e-3) where the paper reads "about 4e-3", the transit time is span / V_c
    assert -1.9e-4 < ours["min_v_tip"] < -1.1e-4
    p = ModelParameters()
    assert ours["mean_b_c"] == pytest.approx(p.M_cab * p.gravity / p.K_cab, rel=0.02)
    assert ours["transit_time"] == pytest.approx(p.span / p.V_c)
    assert ours["transit_time"] - 200.3 == pytest.approx(1.77, abs=0.01)


def test_transit_outputs(one_transit, tmp_path):
    r = one_transit
    assert r.t[1] - r.t[0] == pytest.approx(1 / 11.57)
    for name in ["theta_A1", "theta_A4", "theta_B1", "theta_B2", "theta_C", "theta_cab", "b_c", "v_tip",
                 "acc_P1", "acc_P8", "acc_A1", "acc_A4", "acc_B1", "acc_B2", "acc_C",
                 "acc_cab_vert", "acc_cab_horiz"]:
        assert name in r.channels
    t0, t1 = r.transits[0]
    on = (r.t >= t0) & (r.t < t1)
    assert np.all(np.isfinite(r["theta_cab"][on])) and np.all(np.isnan(r["theta_cab"][~on]))
    assert np.all(np.isfinite(r["acc_P1"]))
    # the cabin swings little with the consistent coupling (< 0.01 rad)
    assert np.nanmax(np.abs(r["theta_cab"])) < 0.01
    # the roller pair 1 is lifted by the grip as T passes it: theta_A1 largest then
    tP1 = (r.t >= 0.177 / 0.014) & (r.t <= (0.177 + 0.431) / 0.014)
    assert np.max(np.abs(r["theta_A1"][tP1])) == pytest.approx(np.max(np.abs(r["theta_A1"][on])))
    # free oscillation decays after the exit: the last 10 time units are much quieter
    late = r.t > r.t[-1] - 10
    assert np.max(np.abs(r["theta_A1"][late])) < 0.1 * np.max(np.abs(r["theta_A1"]))
    # acceleration outputs are the second derivative of the normal displacement
    f = tmp_path / "x.parquet"
    r.to_parquet(f)
    import pandas as pd
    df = pd.read_parquet(f)
    assert list(df.columns[:2]) == ["t", "theta_A1"] and len(df) == len(r.t)


def test_accelerations_are_second_derivatives():
    # integrate the transit with damping, check acc_P1 against d2/dt2 of the P1 normal position
    r = simulate_transits(sample_rate=20.0, tail=0.0, n_cabins=1)
    m = RollerBatteryModel()
    from model.kinematics import BatteryKinematics
    kin = BatteryKinematics(m.params)
    names = [f"theta_A{j}" for j in range(1, 5)] + ["theta_B1", "theta_B2", "theta_C", "v_tip"]
    Z = np.vstack([r[n] for n in names]).T
    y = kin.positions(Z)[:, 0, 1]
    dt = 1 / 20.0
    d2 = (y[2:] - 2 * y[1:-1] + y[:-2]) / dt**2
    acc = r["acc_P1"][1:-1]
    sel = slice(100, 3000)
    err = np.sqrt(np.mean((d2[sel] - acc[sel]) ** 2)) / np.sqrt(np.mean(acc[sel] ** 2))
    assert err < 0.05


def test_free_phase_linear_matches_nonlinear_at_small_amplitude():
    sim = TransitSimulator()
    n = sim.model.layout.size
    q0 = np.zeros(n)
    q0[:7] = [0.002, -0.001, 0.001, 0.002, 0.0005, -0.0005, 0.0003]
    times = np.linspace(0, 40, 401)
    ql, _, al = sim.linear_free_response(q0, np.zeros(n), 0.0, times)
    ts, Q, V, A = sim.integrate(q0, np.zeros(n), 0.0, 40.0, t_entry=None, step=0.02)
    qn = np.array([np.interp(times, ts, Q[:, k]) for k in range(7)]).T
    assert np.max(np.abs(qn - ql[:, :7])) < 0.01 * np.max(np.abs(q0))


def test_several_cabins_and_wire_frequency():
    p = ModelParameters()
    r = simulate_transits(p, n_cabins=2, spacing=4.0, tail=20.0, sample_rate=5.0, step=0.1)
    assert len(r.transits) == 2
    (a0, a1), (b0, b1) = r.transits
    assert b0 - a0 == pytest.approx(4.0 / p.V_c)
    on2 = (r.t >= b0) & (r.t < b1)
    gap = (r.t >= a1) & (r.t < b0)
    assert np.all(np.isnan(r["b_c"][gap])) and np.all(np.isfinite(r["b_c"][on2]))
    # the second transit repeats the first (the gap lets the response decay)
    on1 = (r.t >= a0) & (r.t < a1)
    m1 = np.max(np.abs(r["theta_A1"][on1]))
    m2 = np.max(np.abs(r["theta_A1"][on2]))
    assert m2 == pytest.approx(m1, rel=0.02)
    # between cabins the wire pitch drives a steady oscillation at f_c = V_c / L_per
    late = gap & (r.t > b0 - 60)
    x = r["acc_C"][late] - np.mean(r["acc_C"][late])
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    freqs = np.fft.rfftfreq(len(x), d=1 / 5.0)
    assert freqs[np.argmax(spec)] == pytest.approx(p.wire_frequency, abs=0.02)
    with pytest.raises(ValueError, match="spacing"):
        simulate_transits(p, n_cabins=2, spacing=1.0)


def test_coupling_variants_documented_effect():
    # the paper's literal element switching lowers the mean elongation by ~11 %
    p = ModelParameters()
    kw = dict(sample_rate=1.0, tail=0.0, step=0.1, grip=False, wire_force=0.0)
    b_static = p.M_cab * p.gravity / p.K_cab
    literal = np.nanmean(simulate_transits(p, coupling="paper", **kw)["b_c"])
    consistent = np.nanmean(simulate_transits(p, coupling="consistent", **kw)["b_c"])
    assert literal == pytest.approx(0.89 * b_static, rel=0.03)
    assert consistent == pytest.approx(b_static, rel=0.02)


def test_nonlinear_free_phase_option_agrees_with_closed_form():
    kw = dict(speed=0.028, tail=15.0, sample_rate=4.0, step=0.1)
    lin = simulate_transits(free_phase="linear", **kw)
    nl = simulate_transits(free_phase="nonlinear", **kw)
    after = lin.t >= lin.transits[0][1]
    scale = np.max(np.abs(lin["theta_A1"]))
    assert np.max(np.abs(lin["theta_A1"][after] - nl["theta_A1"][after])) < 0.02 * scale
    with pytest.raises(ValueError, match="free_phase"):
        simulate_transits(free_phase="exact", **kw)
