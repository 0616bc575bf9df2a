"""Lazy decoding: block tables + on-request chunks give the same samples as a whole-card decode."""

import warnings

import numpy as np
import pytest

from sensors import read_card, read_dump
from sensors import writer as w
from sensors.synthetic import logger_signals, random_counts, small_placements, tilted_rotation

FAULTS = [w.CorruptBlock(7), w.FifoGap(1500, 70), w.Saturate(20), w.Saturate(21, gyro=True),
          w.UnwrittenBlocks(60, 2), w.Truncate(200, partial_bytes=100)]


@pytest.fixture
def faulty_card(tmp_path):
    counts = random_counts(8000, seed=4)
    w.write_card_counts(tmp_path / "S04", 4, counts, file_max_bytes=512 * 40, faults=FAULTS, first_sample=250)
    return tmp_path / "S04"


def test_lazy_decode_matches_whole_card_decode(faulty_card):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        eager = read_card(faulty_card, lazy=False)
        lazy = read_card(faulty_card)
    assert eager.decoded and not lazy.decoded
    assert (lazy.first_sample, lazy.n_samples, lazy.n_valid) == (eager.first_sample, eager.n_samples, eager.n_valid)
    v = np.flatnonzero(eager.valid)
    assert (lazy.first_valid, lazy.last_valid) == (v[0], v[-1])
    assert [f.to_dict() for f in lazy.faults] == [f.to_dict() for f in eager.faults]
    rng = np.random.default_rng(0)
    for a, b in [(0, lazy.n_samples), (0, 1), (34, 36), (240, 1700)] + [tuple(sorted(rng.integers(-5, 7000, 2))) for _ in range(20)]:
        got = lazy.decode(a, b)
        want = eager.decode(a, b)
        for g, x in zip(got, want):
            assert np.array_equal(g, x), (a, b)
    assert not lazy.decoded  # ranges never materialise the card
    assert np.array_equal(lazy.acc(stride=3), eager.acc(stride=3), equal_nan=True)
    assert np.array_equal(lazy.temperature(), eager.temperature(), equal_nan=True)
    # the compatibility arrays decode the whole card on first use
    assert np.array_equal(lazy.counts, eager.counts) and np.array_equal(lazy.gyro_saturated, eager.gyro_saturated)
    assert lazy.decoded


def test_body_signals_in_chunks_and_channels_stay_lazy(tmp_path):
    pls = small_placements((1, 2))
    cards = []
    for p in pls:
        acc, gyro, temp = logger_signals(60_000, rotation=tilted_rotation(p.axis_normal, p.axis_along, 1.0),
                                         ppm=0.0 if p.id == 1 else 27.0, seed=p.id)
        faults = [w.FifoGap(30_000, 100)] if p.id == 2 else []
        cards.append(w.CardSpec(p.id, acc, gyro, temp, options={"faults": faults, "file_max_bytes": 512 * 300}))
    w.write_dump(tmp_path, cards, pls)
    with pytest.warns(Warning):
        d = read_dump(tmp_path)
    d.align(ppm={2: 27.0})
    whole = d.body_signals(2, chunk_samples=1 << 22)
    parts = d.body_signals(2, chunk_samples=4_099)
    for k in whole:
        if whole[k].dtype.kind == "f":  # the interpolation weights differ by rounding only
            assert np.allclose(whole[k], parts[k], rtol=0, atol=1e-9, equal_nan=True), k
        else:
            assert np.array_equal(whole[k], parts[k]), k
    i = int(np.searchsorted(whole["sample"], 30_050))  # logger-2 samples 30000..30099 are lost
    assert not whole["valid"][i - 40 : i + 40].any() and whole["valid"][: i - 60].all() and whole["valid"][i + 60 :].all()
    mc = d.channels("acc", "all")
    assert mc.data.shape[0] == 6 and not any(r.decoded for r in d.recordings.values())


@pytest.mark.parametrize("stride", [1, 2, 7, 35, 36, 100])
def test_strided_conversion_matches_whole_card(faulty_card, stride):
    """acc(stride) gathers only the blocks of the columns kept: the same values as a whole decode."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        eager = read_card(faulty_card, lazy=False)
        lazy = read_card(faulty_card)
    for fn in ("acc", "gyro", "temperature"):
        a, b = getattr(eager, fn)(stride), getattr(lazy, fn)(stride)
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), (fn, stride)
    c, v = lazy._table.decode_strided(stride)
    assert np.array_equal(c, eager.counts[::stride]) and np.array_equal(v, eager.valid[::stride])
