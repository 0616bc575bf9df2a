"""Segment placement per valid stretch (``placement="stretch"``) with periodic excluded intervals."""

import numpy as np
import pytest
from scipy import signal

from oma.spectral import spectral_matrix

N, HOP = 256, 128
# Nine "transits" of 500 samples every 2000 samples, as cabins on a ropeway.
EXCL = [(k * 2000, k * 2000 + 500) for k in range(1, 10)]


@pytest.fixture(scope="module")
def noise3():
    rng = np.random.default_rng(11)
    x = rng.standard_normal((3, 20000))
    x[1] += 0.5 * x[0]
    x[2] = np.convolve(x[2], [1, 0.5, 0.25], mode="same") + 2.0
    return x


def _expected_stretch_starts():
    # [0, 2000): 14 on the grid (last at 1664) + one right-aligned at 1744
    # (overlap 176/256 = 69 % <= 75 %); [2500 + 2000 k, 4000 + 2000 k), k = 0..7:
    # 10 + one at +1244 (overlap 64 %); [18500, 20000) ends the record: 10, no extra.
    starts = list(range(0, 1665, HOP)) + [1744]
    for k in range(8):
        a = 2500 + 2000 * k
        starts += list(range(a, a + 1153, HOP)) + [a + 1244]
    starts += list(range(18500, 18500 + 1153, HOP))
    return np.array(starts)


def _mean_csd(x, starts):
    p = 0
    for s in starts:
        seg = x[:, s : s + N]
        _, ps = signal.csd(seg[:, None, :], seg[None, :, :], fs=100.0, nperseg=N, detrend="linear")
        p = p + ps
    return (p / len(starts)).transpose(2, 0, 1)


def test_periodic_exclusions_use_more_of_the_record(noise3):
    grid = spectral_matrix(noise3, 100.0, segment_length=N, exclude=EXCL, precision="double")
    st = spectral_matrix(noise3, 100.0, segment_length=N, exclude=EXCL, precision="double", placement="stretch")
    starts = _expected_stretch_starts()
    assert st.n_segments_used == starts.size == 113
    # Record-wide grid: 155 positions, those touching an interval are dropped.
    g = np.arange(0, 20000 - N + 1, HOP)
    touch = np.array([any(s < b and s + N > a for a, b in EXCL) for s in g])
    assert grid.n_segments_used == int((~touch).sum()) == 102
    # Counts refer to the record-wide grid in both placements.
    assert st.n_segments_excluded == grid.n_segments_excluded == int(touch.sum())
    assert st.n_segments_skipped == grid.n_segments_skipped == 0
    # Everything outside the intervals is covered, but the last 92 samples of the record.
    assert st.n_samples_used == 20000 - 9 * 500 - 92
    cover = np.zeros(20000, bool)
    for s0 in g[~touch]:
        cover[s0 : s0 + N] = True
    assert grid.n_samples_used == int(cover.sum()) == 14336
    assert st.used_fraction == pytest.approx(0.7704) and grid.used_fraction == pytest.approx(0.7168)
    # The estimate is the plain average over exactly those segments.
    p = _mean_csd(noise3, starts)
    assert np.abs(st.matrix - p).max() <= 1e-12 * np.abs(p).max()


def test_stretch_placement_streamed_and_with_missing_samples(noise3):
    """Missing samples end a stretch like an excluded interval; chunks give the same result."""
    x = noise3.copy()
    x[0, 7000:7010] = np.nan  # splits the stretch [6500, 8000)
    ref = spectral_matrix(x, 100.0, segment_length=N, exclude=EXCL, precision="double", placement="stretch")
    # [6500, 7000): 2 on the grid (6500, 6628) + one at 6744 (overlap 55 %); [7010, 8000): 6 + one at 7744.
    starts = _expected_stretch_starts()
    starts = np.concatenate([starts[(starts < 6500) | (starts >= 8000)],
                             [6500, 6628, 6744], np.arange(7010, 7010 + 641, HOP), [7744]])
    starts.sort()
    assert ref.n_segments_used == starts.size
    assert ref.n_segments_skipped == 2  # grid positions 6784 and 6912 touch the NaNs, not a transit
    p = _mean_csd(x, starts)
    assert np.abs(ref.matrix - p).max() <= 1e-12 * np.abs(p).max()
    v = np.isfinite(x)
    for chunk in (300, 777, 5000):
        it = ((noise3[:, i : i + chunk], v[:, i : i + chunk]) for i in range(0, 20000, chunk))
        s = spectral_matrix(it, 100.0, segment_length=N, exclude=EXCL, precision="double", placement="stretch",
                            n_blocks=4, block_samples=5000)
        assert s.n_segments_used == ref.n_segments_used and s.n_samples_used == ref.n_samples_used
        assert s.block_segments.sum() == s.n_segments_used
        np.testing.assert_allclose(s.matrix, ref.matrix, rtol=0, atol=1e-13 * np.abs(ref.matrix).max())


@pytest.mark.parametrize("nseg,overlap", [(256, 0.5), (500, 0.25), (128, 0.0)])
def test_no_exclusion_unchanged(noise3, nseg, overlap):
    """Without gaps the stretch placement is the record-wide grid: equal to scipy.signal.csd."""
    g = spectral_matrix(noise3, 100.0, segment_length=nseg, overlap=overlap, precision="double", n_blocks=3)
    s = spectral_matrix(noise3, 100.0, segment_length=nseg, overlap=overlap, precision="double", n_blocks=3,
                        placement="stretch")
    _, p = signal.csd(noise3[:, None, :], noise3[None, :, :], fs=100.0, nperseg=nseg,
                      noverlap=int(overlap * nseg), detrend="linear")
    p = p.transpose(2, 0, 1)
    assert s.n_segments_used == g.n_segments_used == (20000 - nseg) // (nseg - int(overlap * nseg)) + 1
    np.testing.assert_array_equal(s.matrix, g.matrix)
    np.testing.assert_array_equal(s.block_matrices, g.block_matrices)
    assert np.abs(s.matrix - p).max() <= 1e-12 * np.abs(p).max()


def test_bad_placement():
    with pytest.raises(ValueError, match="placement"):
        spectral_matrix(np.zeros((1, 1000)), 100.0, segment_length=16, placement="centred")


def test_stretch_placement_memory_does_not_grow_with_record_length():
    """Streaming is kept: peak traced memory for an 8x longer record (with its transits) stays the same."""
    import tracemalloc

    rng = np.random.default_rng(3)
    chunk = rng.standard_normal((4, 50_000))

    def peak(n_chunks):
        excl = [(a, a + 3000) for a in range(7000, 50_000 * n_chunks, 20_000)]
        tracemalloc.start()
        s = spectral_matrix((chunk for _ in range(n_chunks)), 1000.0, segment_length=2048, workers=1,
                            exclude=excl, placement="stretch")
        _, pk = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert s.used_fraction > 0.8
        return pk

    small, large = peak(5), peak(40)
    assert large < 1.1 * small, (small, large)
