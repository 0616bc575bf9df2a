import numpy as np
import pytest

from sensors.orientation import body_up, estimate_orientation, nominal_rotation, rotation_between
from sensors.synthetic import G, logger_signals, tilted_rotation


def _true_gravity_angle(R_true, R0, up):
    u_true = R_true.T @ up
    v_nom = R0.T @ up
    return np.degrees(np.arccos(np.clip(u_true @ v_nom, -1, 1)))


def test_nominal_rotation_is_proper_and_maps_axes():
    for an, al in [("+x", "+y"), ("+z", "+x"), ("+y", "+x"), ("-x", "+z")]:
        R = nominal_rotation(an, al)
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    R = nominal_rotation("+z", "+x")
    assert np.allclose(R @ [0, 0, 1], [1, 0, 0]) and np.allclose(R @ [1, 0, 0], [0, 1, 0])
    with pytest.raises(ValueError):
        nominal_rotation("+x", "-x")


def test_rotation_between():
    rng = np.random.default_rng(0)
    for _ in range(20):
        u, v = rng.normal(size=3), rng.normal(size=3)
        Q = rotation_between(u, v)
        assert np.allclose(Q @ (u / np.linalg.norm(u)), v / np.linalg.norm(v))
        assert np.allclose(Q @ Q.T, np.eye(3)) and np.isclose(np.linalg.det(Q), 1)
    Q = rotation_between([0, 0, 1], [0, 0, -1])
    assert np.allclose(Q @ [0, 0, 1], [0, 0, -1])


@pytest.mark.parametrize("axes,inc", [(("+x", "+y"), -9.0), (("+z", "+x"), 12.0), (("+y", "+x"), 0.0)])
@pytest.mark.parametrize("rest", ["auto", "mean", "rest"])
def test_recovers_known_tilt_with_noise(axes, inc, rest):
    R_true = tilted_rotation(*axes, tilt_deg=3.0)
    acc, _, _ = logger_signals(60_000, rotation=R_true, inclination_deg=inc, noise=0.05, vib=0.3, seed=4)
    o = estimate_orientation(acc, *axes, inclination_deg=inc, rest=rest)
    R0 = nominal_rotation(*axes)
    up = body_up(inc)
    # measured vertical in the sensor frame (direction cosines) within 0.1 deg of the truth
    u_true = R_true.T @ up
    assert np.degrees(np.arccos(np.clip(o.gravity_cosines @ u_true, -1, 1))) < 0.1
    # misalignment (tilt from nominal once phi is accounted for) and tilt of the normal axis
    assert abs(o.misalignment_deg - _true_gravity_angle(R_true, R0, up)) < 0.1
    assert abs(o.tilt_deg - np.degrees(np.arccos(np.clip(R0[0] @ u_true, -1, 1)))) < 0.1
    # the rotation sends the measured gravity exactly to the body's up, and the true rotation's
    # rows agree with the estimate up to the rotation about gravity that gravity cannot see
    assert np.allclose(o.rotation @ o.gravity_cosines, up, atol=1e-12)
    assert np.degrees(np.arccos(np.clip((o.rotation @ u_true) @ up, -1, 1))) < 0.1
    assert o.gravity_m_s2 == pytest.approx(G, rel=2e-3)


def test_tilt_about_gravity_is_not_seen_and_nominal_heading_kept():
    R_true = tilted_rotation("+z", "+x", 4.0, about=(0, 0, 1))  # rotation about the vertical sensor axis
    acc, _, _ = logger_signals(20_000, rotation=R_true, noise=0.01, vib=0.0)
    o = estimate_orientation(acc, "+z", "+x")
    assert o.misalignment_deg < 0.05 and np.allclose(o.rotation, nominal_rotation("+z", "+x"), atol=2e-3)


def test_battery_tilt_includes_phi_r():
    R0 = nominal_rotation("+x", "+y")
    acc, _, _ = logger_signals(20_000, rotation=R0, inclination_deg=-10.0, noise=0.01, vib=0.0)
    o = estimate_orientation(acc, "+x", "+y", inclination_deg=-10.0)
    assert o.tilt_deg == pytest.approx(10.0, abs=0.05) and o.misalignment_deg < 0.05
    body = o.to_body(acc)
    assert np.mean(body[0]) == pytest.approx(G * np.cos(np.radians(10)), abs=0.01)
    assert np.mean(body[1]) == pytest.approx(G * np.sin(np.radians(-10)), abs=0.01)


def test_quiet_window_is_found():
    R = nominal_rotation("+x", "+y")
    acc, _, _ = logger_signals(30_000, rotation=R, vib=2.0, seed=1)
    acc[:, 10_000:14_000] = (R.T @ np.array([G, 0, 0]))[:, None]
    o = estimate_orientation(acc, "+x", "+y", rest="rest")
    assert o.method == "rest" and 10_000 <= o.window[0] and o.window[1] <= 14_000


def test_quiet_window_is_found_with_gaps():
    """The masked path (a logger with gaps) finds the quiet window the unmasked one finds, and skips a gap."""
    R = nominal_rotation("+x", "+y")
    acc, _, _ = logger_signals(30_000, rotation=R, vib=2.0, seed=1)
    acc[:, 10_000:14_000] = (R.T @ np.array([G, 0, 0]))[:, None]
    acc[:, 20_000:26_000] = np.nan  # a gap: no variance at all, but not valid
    acc[1, 500] = np.nan
    o = estimate_orientation(acc, "+x", "+y", rest="rest")
    assert o.method == "rest" and 10_000 <= o.window[0] and o.window[1] <= 14_000
    assert o.misalignment_deg < 1e-6


def test_missing_samples_ignored():
    R = tilted_rotation("+x", "+y", 2.0)
    acc, _, _ = logger_signals(10_000, rotation=R, noise=0.01, vib=0.0)
    acc[:, 3000:5000] = np.nan
    o = estimate_orientation(acc, "+x", "+y", rest="mean")
    assert np.isfinite(o.rotation).all() and abs(o.misalignment_deg - _true_gravity_angle(R, nominal_rotation("+x", "+y"), body_up(0))) < 0.1


def test_body_to_sensor_round_trip_through_orientation():
    from sensors.synthetic import body_to_sensor

    rng = np.random.default_rng(3)
    a_body = 0.2 * rng.standard_normal((3, 30_000))
    acc = body_to_sensor(a_body, "+z", "+x", inclination_deg=-7.0, tilt_deg=0.0)
    o = estimate_orientation(acc, "+z", "+x", inclination_deg=-7.0, rest="mean")
    assert o.misalignment_deg < 0.05
    back = o.to_body(acc) - (G * body_up(-7.0))[:, None]
    assert np.allclose(back, a_body, atol=0.01)


def test_logger_without_samples_has_no_tilt(tmp_path):
    """A card whose only file has a header and no block: nominal rotation, no tilt, and the reason."""
    import warnings

    from sensors import read_dump
    from sensors.synthetic import random_counts, small_placements
    from sensors.writer import CardSpec, write_dump

    pls = small_placements((1, 2))
    write_dump(tmp_path, [CardSpec(p.id, counts=random_counts(3000, p.id)) for p in pls], pls)
    f = tmp_path / "S02" / "LOG00000.BIN"
    f.write_bytes(f.read_bytes()[:512])  # header only
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = read_dump(tmp_path)
    assert d.recordings[2].n_valid == 0
    o = d.orientation(2)
    assert o.method == "nominal" and np.isnan(o.tilt_deg) and np.isnan(o.misalignment_deg)
    assert "no valid sample" in o.note and o.to_dict()["note"] == o.note
    assert np.allclose(o.rotation, nominal_rotation(pls[1].axis_normal, pls[1].axis_along))
    o1 = d.orientation(1)
    assert o1.method != "nominal" and np.isfinite(o1.tilt_deg) and o1.note == ""
