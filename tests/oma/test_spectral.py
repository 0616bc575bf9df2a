import numpy as np
import pytest
from scipy import signal

from oma.spectral import spectral_matrix


@pytest.fixture(scope="module")
def noise3():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((3, 20000))
    x[1] += 0.5 * x[0]
    x[2] = np.convolve(x[2], [1, 0.5, 0.25], mode="same") + 2.0 + 1e-4 * np.arange(20000)
    return x


def _scipy_csd(x, fs, **kw):
    f, p = signal.csd(x[:, None, :], x[None, :, :], fs=fs, **kw)
    return f, p.transpose(2, 0, 1)


@pytest.mark.parametrize("detrend", ["constant", "linear"])
@pytest.mark.parametrize("nseg,overlap", [(256, 0.5), (500, 0.25), (128, 0.0)])
def test_equals_scipy_csd_double(noise3, detrend, nseg, overlap):
    s = spectral_matrix(noise3, 100.0, segment_length=nseg, overlap=overlap, detrend=detrend, precision="double")
    f, p = _scipy_csd(noise3, 100.0, nperseg=nseg, noverlap=int(overlap * nseg), detrend=detrend)
    np.testing.assert_allclose(s.frequencies_hz, f)
    # Round-off only (double precision).
    assert np.abs(s.matrix - p).max() <= 1e-12 * np.abs(p).max()


def test_single_precision_close_to_scipy(noise3):
    s = spectral_matrix(noise3, 100.0, segment_length=256)
    _, p = _scipy_csd(noise3, 100.0, nperseg=256, detrend="linear")
    # float32 FFT: ~1e-7 relative; 1e-5 leaves margin.
    assert np.abs(s.matrix - p).max() <= 1e-5 * np.abs(p).max()


def test_chunk_iterator_equals_array(noise3):
    a = spectral_matrix(noise3, 100.0, segment_length=256, precision="double")
    chunks = (noise3[:, i : i + 777] for i in range(0, noise3.shape[1], 777))
    b = spectral_matrix(chunks, 100.0, segment_length=256, precision="double")
    assert a.n_segments_used == b.n_segments_used
    np.testing.assert_allclose(b.matrix, a.matrix, rtol=0, atol=1e-14 * np.abs(a.matrix).max())


def test_reader_reusing_its_buffer(noise3):
    """A reader that overwrites one chunk buffer (as file readers do) gives the same result."""
    a = spectral_matrix(noise3, 100.0, segment_length=256, precision="double")

    def reader(chunk=300):
        buf = np.empty((3, chunk))
        for i in range(0, noise3.shape[1], chunk):
            m = min(chunk, noise3.shape[1] - i)
            buf[:, :m] = noise3[:, i : i + m]
            yield buf[:, :m]
            buf[:] = np.nan  # the consumer must not keep a view

    b = spectral_matrix(reader(), 100.0, segment_length=256, precision="double")
    assert b.n_segments_skipped == 0
    np.testing.assert_allclose(b.matrix, a.matrix, atol=1e-14 * np.abs(a.matrix).max())
    b = spectral_matrix(reader(100), 100.0, segment_length=256, precision="double")
    np.testing.assert_allclose(b.matrix, a.matrix, atol=1e-14 * np.abs(a.matrix).max())


def test_nan_gap_segments_skipped_and_counted(noise3):
    x = noise3.copy()
    x[1, 5000:5010] = np.nan
    s = spectral_matrix(x, 100.0, segment_length=256, precision="double")
    # Segments (step 128) touching samples 5000..5009: starts 4864, 4992 -> 2 segments.
    assert s.n_segments_skipped == 2
    total = (x.shape[1] - 256) // 128 + 1
    assert s.n_segments_used == total - 2
    assert np.all(np.isfinite(s.matrix))
    # Same result with a valid mask instead of NaN.
    v = np.ones(x.shape, dtype=bool)
    v[1, 5000:5010] = False
    s2 = spectral_matrix(noise3, 100.0, segment_length=256, precision="double", valid=v)
    np.testing.assert_allclose(s2.matrix, s.matrix)
    # Chunked with (chunk, valid) tuples.
    s3 = spectral_matrix(((noise3[:, i : i + 1000], v[:, i : i + 1000]) for i in range(0, 20000, 1000)),
                         100.0, segment_length=256, precision="double")
    np.testing.assert_allclose(s3.matrix, s.matrix, atol=1e-14 * np.abs(s.matrix).max())
    assert s3.n_segments_skipped == 2


def test_exclude_intervals(noise3):
    s = spectral_matrix(noise3, 100.0, segment_length=256, exclude=[(10000, 10001)])
    assert s.n_segments_excluded == 2 and s.n_segments_skipped == 0
    assert s.used_fraction == pytest.approx(1.0, abs=0.01)


def test_band_keeps_lines_only(noise3):
    full = spectral_matrix(noise3, 100.0, segment_length=256, precision="double")
    b = spectral_matrix(noise3, 100.0, segment_length=256, band=(10.0, 20.0), precision="double")
    sel = (full.frequencies_hz >= 10) & (full.frequencies_hz <= 20)
    np.testing.assert_allclose(b.frequencies_hz, full.frequencies_hz[sel])
    np.testing.assert_allclose(b.matrix, full.matrix[sel])


def test_blocks_average_to_total(noise3):
    s = spectral_matrix(noise3, 100.0, segment_length=256, n_blocks=4, precision="double")
    assert s.block_matrices.shape == (4,) + s.matrix.shape
    assert s.block_segments.sum() == s.n_segments_used
    avg = np.einsum("b,bfij->fij", s.block_segments, s.block_matrices) / s.n_segments_used
    np.testing.assert_allclose(avg, s.matrix, atol=1e-13 * np.abs(s.matrix).max())


def test_streamed_decimation_matches_the_offline_filter():
    """The streamed, chunked decimation equals filtering the whole record at once, then keeping every q-th sample.

    (The filter itself, :func:`oma.spectral.anti_alias_sos`, is tested in tests/oma/test_aliasing.py.)
    """
    from oma.spectral import anti_alias_sos

    rng = np.random.default_rng(2)
    x = rng.standard_normal((2, 200000))
    x[1] = signal.lfilter([1], [1, -0.9], x[1])
    s = spectral_matrix(x, 1000.0, decimate=10, segment_length=512, precision="double", detrend="constant")
    y = signal.sosfilt(anti_alias_sos(10), x, axis=1)[:, ::10]
    _, p = _scipy_csd(y, 100.0, nperseg=512, detrend="constant")
    sel = s.frequencies_hz < 40  # the pass band, 0.8 of the new Nyquist frequency
    rel = np.abs(s.matrix[sel] - p[sel]) / np.abs(p[sel]).max()
    # the streamed filter starts from the first sample's level (no start-up step): the first segment differs
    assert rel.max() < 0.005


def test_errors():
    x = np.zeros((2, 100))
    with pytest.raises(ValueError, match="too short"):
        spectral_matrix(x, 100.0, segment_length=256)
    with pytest.raises(ValueError, match="sample_rate"):
        spectral_matrix(x, 0.0, segment_length=16)
    with pytest.raises(ValueError, match="overlap"):
        spectral_matrix(x, 100.0, segment_length=16, overlap=1.0)
    with pytest.raises(ValueError, match="valid mask"):
        spectral_matrix(x, 100.0, segment_length=16, valid=np.ones((2, 50), bool))
    with pytest.raises(ValueError, match="no usable segment"):
        spectral_matrix(np.full((2, 1000), np.nan), 100.0, segment_length=16)
    with pytest.raises(ValueError, match="band"):
        spectral_matrix(np.ones((2, 1000)), 100.0, segment_length=16, band=(60.0, 70.0))
    with pytest.raises(ValueError, match="real"):
        spectral_matrix(np.ones((2, 1000), complex), 100.0, segment_length=16)


def test_one_channel_and_constant_channel():
    rng = np.random.default_rng(0)
    s = spectral_matrix(rng.standard_normal(5000), 100.0, segment_length=256)
    assert s.matrix.shape == (129, 1, 1)
    x = np.vstack([rng.standard_normal(5000), np.full(5000, 9.81)])
    s = spectral_matrix(x, 100.0, segment_length=256)
    # float32 FFT round-off of a 9.81 offset only.
    assert np.abs(s.matrix[:, 1, 1]).max() < 1e-9 * np.abs(s.matrix[:, 0, 0]).max()


def test_memory_does_not_grow_with_record_length():
    """Peak traced memory for 4x more chunks stays the same (streaming)."""
    import tracemalloc

    rng = np.random.default_rng(3)
    chunk = rng.standard_normal((4, 50_000))

    def peak(n_chunks, workers):
        tracemalloc.start()
        spectral_matrix((chunk for _ in range(n_chunks)), 1000.0, segment_length=2048, workers=workers)
        _, pk = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return pk

    # One thread: deterministic peak; an 8x longer record must not need more.
    small, large = peak(5, 1), peak(40, 1)
    assert large < 1.1 * small, (small, large)
    # Threads: transient peaks depend on scheduling (measured up to +25 %), not on length.
    small, large = peak(5, 2), peak(40, 2)
    assert large < 1.6 * small, (small, large)


def test_blocks_with_iterator_need_block_samples(noise3):
    with pytest.raises(ValueError, match="block_samples"):
        spectral_matrix(iter([noise3]), 100.0, segment_length=256, n_blocks=2)
    s = spectral_matrix(iter([noise3[:, :10000], noise3[:, 10000:]]), 100.0, segment_length=256,
                        n_blocks=2, block_samples=10000, precision="double")
    assert s.block_segments.sum() == s.n_segments_used and np.all(s.block_segments > 0)
