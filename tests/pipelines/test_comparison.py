import numpy as np
import pytest

from oma.modes import Mode, ModeSet
from pipelines.comparison import comparison_table, shared_mac_matrix

POINTS = ("S01", "S02", "S03", "S04")


def _set(freqs, shapes, source):
    return ModeSet(tuple(Mode(f, 0.02, np.asarray(s, float)) for f, s in zip(freqs, shapes)), POINTS, source)


def test_pairs_by_shape_when_frequencies_cross():
    shapes = np.eye(4)
    ident = _set([5.0, 5.3, 8.0], shapes[:3], "identified")
    # the model swaps the frequency order of the first two modes: shapes must decide
    model = _set([5.35, 5.05, 8.4, 12.0], [shapes[1], shapes[0], shapes[2], shapes[3]], "model")
    table = comparison_table(ident, model, time_scale_s=0.01)
    assert list(table["mode"]) == [1, 2, 3]
    assert list(table["model_mode"]) == [1, 2, 3]  # sorted model set: 5.05 (shape 0), 5.35 (shape 1), 8.4
    np.testing.assert_allclose(table["mac"], 1.0)
    np.testing.assert_allclose(table["frequency_error_pct"], [1.0, 100 * (5.35 - 5.3) / 5.3, 5.0])
    np.testing.assert_allclose(table["frequency_model_nd"], [0.0505, 0.0535, 0.084])


def test_shared_mac_uses_common_points_only():
    ident = _set([5.0], [[1, 0, 0, 0]], "identified")
    model = ModeSet((Mode(5.0, shape=np.array([1.0, 0.0])),), ("S01", "S09"), "model")
    macs, common = shared_mac_matrix(ident, model)
    assert common == ("S01",)
    assert macs.shape == (1, 1) and macs[0, 0] == pytest.approx(1.0)


def test_bad_time_scale():
    ident = _set([5.0], [[1, 0, 0, 0]], "identified")
    with pytest.raises(ValueError, match="time scale"):
        comparison_table(ident, ident, time_scale_s=0)
