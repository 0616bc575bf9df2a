"""The named stages of the Welch estimate: the segment planner and the accumulator of the sums."""

import numpy as np
import pytest

from oma.spectral import SegmentPlanner, SpectralAccumulator, welch_settings


def _feed(planner, bad, sizes):
    """Stream ``bad`` to the planner in chunks of these sizes, keeping only what it says it still needs."""
    out, buf, first, i, k = [], bad[:0], 0, 0, 0
    while i < bad.size:
        n = sizes[k % len(sizes)]
        k += 1
        buf = np.concatenate([buf, bad[i : i + n]])
        i += n
        out.append(planner.plan(buf, first))
        keep = planner.first_needed(first, first + buf.size)
        buf, first = buf[keep - first :], keep
    return np.concatenate(out)


def _record(seed, n=20000):
    rng = np.random.default_rng(seed)
    bad = np.zeros(n, dtype=bool)
    for a in rng.integers(0, n, 4):
        bad[a : a + rng.integers(1, 300)] = True
    excl = np.sort(rng.integers(0, n, (3, 1)), axis=0) + np.array([[0, 700]])
    return bad, excl


@pytest.mark.parametrize("seed", range(4))
def test_grid_placement_is_every_clean_position_of_the_record_wide_grid(seed):
    nseg, step = 1024, 512
    bad, excl = _record(seed)
    planner = SegmentPlanner(nseg, step, excl, "grid")
    got = _feed(planner, bad, [3000, 777, 5000])
    grid = np.arange(0, bad.size - nseg + 1, step)
    touches_bad = np.array([bad[s : s + nseg].any() for s in grid])
    touches_excl = np.array([any(s < b and s + nseg > a for a, b in excl) for s in grid])
    assert got.tolist() == grid[~touches_bad & ~touches_excl].tolist()
    assert planner.n_excluded == int(touches_excl.sum())
    assert planner.n_skipped == int((touches_bad & ~touches_excl).sum())


@pytest.mark.parametrize("seed", range(4))
def test_stretch_placement_fills_each_valid_stretch_whatever_the_chunks(seed):
    nseg, step = 1024, 512
    bad, excl = _record(seed)
    blocked = bad.copy()
    for a, b in excl:
        blocked[a:b] = True
    whole = _feed(SegmentPlanner(nseg, step, excl, "stretch"), bad, [bad.size])
    assert _feed(SegmentPlanner(nseg, step, excl, "stretch"), bad, [1500, 333, 4000]).tolist() == whole.tolist()
    assert all(not blocked[s : s + nseg].any() for s in whole)
    # within a stretch: a hop grid from its first sample, and at most one extra segment, right-aligned on its end
    edges = np.flatnonzero(np.diff(np.concatenate([[1], blocked.astype(np.int8), [1]])))
    for a, b in zip(edges[::2], edges[1::2]):
        mine = whole[(whole >= a) & (whole < b)]
        if b - a < nseg:
            assert mine.size == 0
            continue
        on_grid = a + step * np.arange((b - a - nseg) // step + 1)
        assert mine[: on_grid.size].tolist() == on_grid.tolist()
        assert mine.size - on_grid.size in (0, 1)
        if mine.size > on_grid.size:
            assert mine[-1] == b - nseg and b < bad.size


def test_stretch_placement_without_gaps_is_the_grid():
    bad = np.zeros(9000, dtype=bool)
    empty = np.zeros((0, 2), dtype=np.int64)
    grid = _feed(SegmentPlanner(1000, 250, empty, "grid"), bad, [2100])
    assert _feed(SegmentPlanner(1000, 250, empty, "stretch"), bad, [2100]).tolist() == grid.tolist()
    assert grid.tolist() == list(range(0, 8001, 250))


def test_accumulator_sums_the_products_per_block():
    rng = np.random.default_rng(0)
    n_ch, n_f, nseg = 3, 300, 64
    X = rng.standard_normal((10, n_ch, n_f)) + 1j * rng.standard_normal((10, n_ch, n_f))
    starts = np.arange(10) * 32  # half-overlapping segments
    acc = SpectralAccumulator(n_f, n_ch, n_blocks=2, block_samples=160, segment_length=nseg, n_threads=3)
    acc.add([X[:3], X[3:6]], starts[:6])  # one block of segments, computed in two parts
    acc.add([X[6:]], starts[6:])
    full = np.einsum("sif,sjf->fij", X.conj(), X)
    assert np.allclose(acc.cross, full, rtol=1e-12)
    assert acc.block_counts.tolist() == [5, 5] and acc.n_segments == 10
    assert np.allclose(acc.blocks.sum(axis=0), full, rtol=1e-12)
    assert acc.covered == 9 * 32 + nseg
    assert np.allclose(acc.fourth, np.sum(np.abs(X) ** 4, axis=0).T, rtol=1e-12)
    scale = np.full(n_f, 0.5)
    matrix, sk, bm, bc = acc.result(scale)
    assert np.allclose(matrix, 0.5 * full / 10) and bc.tolist() == [5, 5]
    assert np.allclose(bm[0], 0.5 * np.einsum("sif,sjf->fij", X[:5].conj(), X[:5]) / 5)


def test_welch_settings_name_the_parameter_at_fault():
    w = welch_settings(1000.0, segment_length=2048, band=(1.0, 40.0), decimate=4)
    assert w.sample_rate_hz == 250.0 and w.step == 1024
    assert w.frequencies_hz[0] >= 1.0 and w.frequencies_hz[-1] <= 40.0 and w.scale.shape == w.frequencies_hz.shape
    with pytest.raises(ValueError, match="placement"):
        welch_settings(1000.0, placement="random")
    with pytest.raises(ValueError, match="no frequency line in band"):
        welch_settings(1000.0, segment_length=64, band=(1.0, 2.0))
