import numpy as np
import pytest

from oma.forcing import ForcingLine, compare_speeds, harmonic_threshold, narrowband_kurtosis, speed_lines


def test_speed_lines_table2_ratios():
    # Paper Table 2 (nondimensional): f1 : f2 : f3 = 1/24.65 : 1/0.253 : 1/0.0236 at the same speed.
    lines = speed_lines(0.014, cabin_spacing_m=24.65, roller_spacing_m=0.253, wire_pitch_m=0.0236,
                        max_frequency_hz=1.0, max_order=1)
    got = {src: f for f, src, k in lines if k == 1}
    assert got["cabin_spacing"] == pytest.approx(5.68e-4, rel=0.03)
    assert got["roller_spacing"] == pytest.approx(0.0560, rel=0.03)
    assert got["wire_pitch"] == pytest.approx(0.5998, rel=0.03)
    assert any(k == 0.5 and src == "roller_spacing" for f, src, k in lines)
    with pytest.raises(ValueError):
        speed_lines(0.0, roller_spacing_m=1.0)


def test_narrowband_kurtosis_sinusoid_vs_random():
    fs = 200.0
    t = np.arange(200_000) / fs
    rng = np.random.default_rng(0)
    sine = np.sin(2 * np.pi * 7.0 * t) + 0.05 * rng.standard_normal(t.size)
    noise = rng.standard_normal(t.size)
    assert narrowband_kurtosis(sine, fs, 7.0) == pytest.approx(1.5, abs=0.1)
    assert narrowband_kurtosis(noise, fs, 7.0) == pytest.approx(3.0, abs=0.3)


def test_harmonic_threshold():
    assert harmonic_threshold(1000) == -0.5
    assert harmonic_threshold(20) < -1.0


def test_compare_speeds():
    modes = [2.1, 3.7]
    v = [5.0, 6.0, 7.0]
    acq = [modes + [v_ / 2.0, 2 * v_ / 2.0] for v_ in v]  # roller-spacing lines move with speed
    out = compare_speeds(acq, v)
    kinds = {(o.acquisition, round(o.frequency_hz, 3)): o.kind for o in out}
    for i, v_ in enumerate(v):
        assert kinds[(i, 2.1)] == "mode" and kinds[(i, 3.7)] == "mode"
        assert kinds[(i, round(v_ / 2.0, 3))] == "forcing"
    with pytest.raises(ValueError):
        compare_speeds([modes], [5.0])


def test_forcing_line_validates_source():
    with pytest.raises(ValueError):
        ForcingLine(1.0, "wind", 1, "")


def test_compare_speeds_on_identification_results():
    """Two acquisitions at 5 and 6 m/s: roller lines (2 m spacing) move, modes stay."""
    from oma.identify import identify_modes
    from oma.synthetic import modal_response

    rng = np.random.default_rng(8)
    shapes = rng.standard_normal((2, 4))
    results = []
    for k, v in enumerate([5.0, 6.0]):
        rec = modal_response([4.2, 7.7], [0.015, 0.012], shapes, duration_s=400, seed=20 + k,
                             harmonics=[(v / 2.0, 0.3), (2 * v / 2.0, 0.3)])
        results.append(identify_modes(rec.data, 1000.0, band=(2.0, 15.0), n_blocks=0))
    out = compare_speeds(results, [5.0, 6.0], tolerance=0.01)
    for o in out:
        if min(abs(o.frequency_hz - 4.2), abs(o.frequency_hz - 7.7)) < 0.05:
            assert o.kind == "mode", o
        if min(abs(o.frequency_hz - o.speed_m_s / 2), abs(o.frequency_hz - o.speed_m_s)) < 0.05:
            # "unmatched" when the line was not detected at the other speed; never "mode".
            assert o.kind in ("forcing", "unmatched"), o
    assert sum(o.kind == "forcing" for o in out) >= 2
