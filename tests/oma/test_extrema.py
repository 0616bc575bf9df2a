import numpy as np
import pytest

from oma._extrema import half_cycle_extrema, zero_crossings


def _by_definition(y, fs, zc):
    """The largest |y| of each half cycle (first one on ties), refined by the parabola through its neighbours."""
    times, amps = [], []
    for a, b in zip(zc[:-1], zc[1:]):
        k = a + 1 + int(np.argmax(np.abs(y[a + 1 : b + 1])))
        y0, y1, y2 = abs(y[k - 1]), abs(y[k]), abs(y[k + 1])
        den = y0 - 2 * y1 + y2
        d = 0.5 * (y0 - y2) / den if den != 0 else 0.0
        times.append((k + d) / fs)
        amps.append(y1 - 0.25 * (y0 - y2) * d)
    return np.asarray(times), np.asarray(amps)


@pytest.mark.parametrize("seed", range(6))
def test_half_cycle_extrema_are_the_definition_bit_for_bit(seed):
    """Long noisy correlations (hundreds of half cycles, the array path), rounded ones with ties and zeros."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(500, 4000))
    t = np.arange(n) / 1000.0
    f = rng.uniform(2, 80)
    y = np.exp(-0.03 * 2 * np.pi * f * t) * np.cos(2 * np.pi * f * t + rng.uniform(0, 6)) + rng.normal(0, 0.05, n)
    if seed % 2:
        y = np.round(y, 1)  # equal neighbours (flat tops) and exact zeros
    zc = zero_crossings(y)
    assert zc.size > 100
    ref_t, ref_a = _by_definition(y, 1000.0, zc)
    for got_t, got_a in (half_cycle_extrema(y, 1000.0, zc), half_cycle_extrema(y, 1000.0)):
        assert got_t.dtype == ref_t.dtype and np.array_equal(got_t, ref_t)
        assert np.array_equal(got_a, ref_a)


def test_half_cycle_extrema_of_a_sampled_cosine():
    """A 5 Hz cosine at 1 kHz: extrema at the half periods (to the parabola's error), amplitude 1."""
    t = np.arange(3000) / 1000.0
    times, amps = half_cycle_extrema(np.cos(2 * np.pi * 5.0 * t + 0.3), 1000.0)
    expect = (np.arange(1, times.size + 1) * np.pi - 0.3) / (2 * np.pi * 5.0)
    assert times.size == 29
    np.testing.assert_allclose(times, expect, atol=2e-5)
    np.testing.assert_allclose(amps, 1.0, atol=1e-4)
