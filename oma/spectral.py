"""Streamed Welch estimate of the cross spectral-density matrix of all channels.

Memory depends on the number of channels and frequency lines, never on the
record length: the record (an in-memory or memory-mapped array, or an iterator
of chunks from a reader) is cut into overlapping segments that are windowed,
Fourier transformed and accumulated block by block as a batched matrix product
``X^H X`` per frequency line. Segments that touch a missing sample (NaN or
``valid == False``) are skipped and counted, never filled; segments that touch
an ``exclude`` interval (e.g. a cabin transit) are left out and counted
separately. With ``placement="stretch"`` each valid stretch between gaps gets
its own hop grid instead of the record-wide one (more segments between
frequent transits; identical when there is no gap).

The estimate equals :func:`scipy.signal.csd` (``scaling="density"``,
``average="mean"``, one-sided): ``matrix[f, i, j] = csd(x_i, x_j)[f]`` in
unit^2/Hz ((m/s^2)^2/Hz for accelerations).

Defaults for 1 kHz IMU data: 16384-sample segments (16.4 s, 0.061 Hz lines),
50 % overlap, Hann window, linear detrending per segment (removes gravity and
slow thermal drift), single-precision FFT and products accumulated in double
precision, no decimation, all lines kept. For modes below ~2 Hz, decimate
(e.g. ``decimate=10``) and keep ``segment_length`` so the lines get finer.

Speed: blocks of segments are transformed in parallel threads and the
per-line products ``X^H X`` are split over the cores by frequency line, with
BLAS set to one thread for the duration of the call (process-wide,
restored afterwards; see :mod:`oma.blas`): threaded BLAS on thousands of tiny
products was measured 2x slower and erratic on the 2-core machine.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Iterable, Iterator, Sequence

import numpy as np
import scipy.fft as sfft
from scipy import signal

from oma.blas import single_thread_blas

__all__ = ["SpectralMatrix", "spectral_matrix", "DEFAULT_SEGMENT_LENGTH"]

DEFAULT_SEGMENT_LENGTH = 16384

_DETRENDS = ("constant", "linear", "none")

# A valid stretch whose hop grid leaves a tail before the next gap gets one more
# segment, right-aligned on the gap, if it overlaps the previous one by at most this.
_MAX_TAIL_OVERLAP = 0.75


@dataclass(frozen=True)
class SpectralMatrix:
    """One-sided cross spectral-density matrix.

    Attributes
    ----------
    frequencies_hz : ndarray, shape (n_f,)
        Frequency of each kept line (Hz).
    matrix : ndarray, shape (n_f, n_channels, n_channels), complex128
        ``matrix[f, i, j]`` = one-sided CSD of channel i with channel j
        (``conj(X_i) X_j``), unit^2/Hz. Hermitian at every line.
    sample_rate_hz : float
        Rate of the analysed samples (after decimation), Hz.
    input_sample_rate_hz : float
        Rate of the input samples, Hz.
    segment_length : int
        Samples per segment (at ``sample_rate_hz``).
    overlap : float
        Fraction of overlap between segments.
    window, detrend : str
        Window name (:func:`scipy.signal.get_window`) and detrending.
    decimate : int
        Decimation factor (1 = none).
    n_segments_used, n_segments_skipped, n_segments_excluded : int
        Segments averaged; left out because they touch a missing sample;
        left out because they touch an ``exclude`` interval.
    n_samples : int
        Input samples seen (per channel).
    n_samples_used : int
        Input samples covered by at least one used segment.
    block_matrices : ndarray or None, shape (n_blocks, n_f, n_channels, n_channels)
        The same estimate from each of ``n_blocks`` consecutive, disjoint parts
        of the record (for uncertainties); NaN for a block with no segment.
    block_segments : ndarray or None, shape (n_blocks,)
        Segments averaged in each block.
    spectral_kurtosis : ndarray, shape (n_f, n_channels)
        ``mean |X|^4 / (mean |X|^2)^2 - 2`` over segments for each channel: 0 for
        a Gaussian (random) signal, -1 for a stationary sinusoid.
    """

    frequencies_hz: np.ndarray
    matrix: np.ndarray
    sample_rate_hz: float
    input_sample_rate_hz: float
    segment_length: int
    overlap: float
    window: str
    detrend: str
    decimate: int
    n_segments_used: int
    n_segments_skipped: int
    n_segments_excluded: int
    n_samples: int
    n_samples_used: int
    block_matrices: np.ndarray | None
    block_segments: np.ndarray | None
    spectral_kurtosis: np.ndarray

    def __post_init__(self) -> None:
        if self.matrix.ndim != 3 or self.matrix.shape[1] != self.matrix.shape[2]:
            raise ValueError(f"matrix must be (n_f, n_ch, n_ch), got {self.matrix.shape}")
        if self.matrix.shape[0] != self.frequencies_hz.shape[0]:
            raise ValueError("frequencies_hz and matrix disagree on the number of lines")

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return int(self.matrix.shape[1])

    @property
    def resolution_hz(self) -> float:
        """Line spacing (Hz)."""
        return self.sample_rate_hz / self.segment_length

    @property
    def used_fraction(self) -> float:
        """Fraction of the input samples covered by used segments."""
        return self.n_samples_used / self.n_samples if self.n_samples else 0.0

    def auto_spectra(self) -> np.ndarray:
        """Auto spectral densities, shape (n_channels, n_f), real (unit^2/Hz)."""
        return np.real(np.einsum("fii->if", self.matrix))


#: stop-band attenuation of the anti-alias filter (dB): a forcing line 100x (40 dB) the ambient level, as the
#: cable's wire-pitch line, falls ~80 dB below the ambient after folding, under any spectral noise floor here
ANTI_ALIAS_STOPBAND_DB = 120.0


def anti_alias_sos(q: int) -> np.ndarray:
    """Anti-alias filter of a decimation by ``q``: elliptic, pass band to 0.8 of the new Nyquist frequency.

    Everything that would fold into the pass band, from ``fs/q - 0.4 fs/q``
    (the new rate minus the pass-band edge) up, is attenuated by
    :data:`ANTI_ALIAS_STOPBAND_DB`. The Chebyshev I filter of
    ``scipy.signal.decimate`` (order 8) only gives 44 dB at 51.3 Hz for a
    decimation 1000 -> 83.3 Hz, and the wire-pitch line, 100x the ambient,
    folded to 32.0 Hz as a 0.05 %-damped "mode" (issue #9).

    Returns
    -------
    ndarray, shape (n_sections, 6)
        Second-order sections (``scipy.signal.sosfilt``).
    """
    if q < 2:
        raise ValueError(f"decimation factor must be >= 2, got {q}")
    wp, ws = 0.8 / q, min(0.999, (2.0 - 0.8) / q)
    order, _ = signal.ellipord(wp, ws, 0.05, ANTI_ALIAS_STOPBAND_DB)
    return signal.ellip(order, 0.05, ANTI_ALIAS_STOPBAND_DB, wp, output="sos")


class _Decimator:
    """Streaming anti-alias filter + downsampling that tracks invalid samples."""

    def __init__(self, q: int, n_ch: int) -> None:
        self.q = q
        self.sos = anti_alias_sos(q)
        imp = np.zeros(400 * q)
        imp[0] = 1.0
        h = np.abs(signal.sosfilt(self.sos, imp))
        above = np.nonzero(h > 1e-7 * h.max())[0]
        # After a missing sample the output is invalid for this many samples.
        self.settle = int(above[-1]) + 1 if above.size else 1
        self.zi = np.zeros((self.sos.shape[0], n_ch, 2))
        self.offset: np.ndarray | None = None
        self.pos = 0
        self.last_bad = -(10**18)

    def __call__(self, x: np.ndarray, bad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=np.float64)
        if self.offset is None:
            first = np.array([row[np.isfinite(row)][0] if np.isfinite(row).any() else 0.0 for row in x])
            self.offset = first
        x = x - self.offset[:, None]
        x[~np.isfinite(x)] = 0.0
        y, self.zi = signal.sosfilt(self.sos, x, axis=1, zi=self.zi)
        m = x.shape[1]
        idx = self.pos + np.arange(m)
        lastbad = np.maximum.accumulate(np.where(bad, idx, self.last_bad))
        lastbad = np.maximum(lastbad, self.last_bad)
        badout = idx - lastbad < self.settle
        if m:
            self.last_bad = int(lastbad[-1])
        keep = (idx % self.q) == 0
        self.pos += m
        return y[:, keep], badout[keep]


def _as_chunks(
    data, valid, chunk: int
) -> tuple[Iterator[tuple[np.ndarray, np.ndarray | None]], int | None]:
    """Normalise the input to an iterator of (chunk (n_ch, m), valid (m,) or None)."""
    if isinstance(data, np.ndarray) or hasattr(data, "__array__") and not isinstance(data, Iterator):
        arr = np.asarray(data) if not isinstance(data, np.ndarray) else data
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2:
            raise ValueError(f"data must be (n_channels, n_samples), got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
            raise ValueError(f"data must be real numbers, got dtype {arr.dtype}")
        n = arr.shape[1]
        v = None
        if valid is not None:
            v = np.asarray(valid, dtype=bool)
            if v.ndim == 1:
                v = v[None, :]
            if v.shape[-1] != n or v.shape[0] not in (1, arr.shape[0]):
                raise ValueError(f"valid mask shape {np.shape(valid)} does not match data shape {arr.shape}")

        def gen():
            for i in range(0, n, chunk):
                yield arr[:, i : i + chunk], (None if v is None else v[:, i : i + chunk])

        return gen(), n
    if valid is not None:
        raise ValueError("with an iterator of chunks, give (chunk, valid) tuples instead of valid=")

    def gen_it():
        for k, item in enumerate(data):
            if isinstance(item, tuple):
                x, vv = item
            else:
                x, vv = item, None
            x = np.asarray(x)
            if x.ndim == 1:
                x = x[None, :]
            if x.ndim != 2:
                raise ValueError(f"chunk {k} must be (n_channels, n_samples), got shape {x.shape}")
            if vv is not None:
                vv = np.asarray(vv, dtype=bool)
                if vv.ndim == 1:
                    vv = vv[None, :]
                if vv.shape[-1] != x.shape[1]:
                    raise ValueError(f"chunk {k}: valid mask shape {vv.shape} does not match {x.shape}")
            yield x, vv

    return gen_it(), None


def _bad_samples(x: np.ndarray, v: np.ndarray | None) -> np.ndarray:
    bad = ~np.isfinite(x).all(axis=0)
    if v is not None:
        bad |= ~v.all(axis=0)
    return bad


def spectral_matrix(
    data: np.ndarray | Iterable,
    sample_rate_hz: float,
    *,
    valid: np.ndarray | None = None,
    segment_length: int = DEFAULT_SEGMENT_LENGTH,
    overlap: float = 0.5,
    window: str | tuple = "hann",
    detrend: str = "linear",
    band: tuple[float, float] | None = None,
    decimate: int | None = None,
    exclude: Sequence[tuple[int, int]] | None = None,
    placement: str = "grid",
    n_blocks: int = 0,
    block_samples: int | None = None,
    precision: str = "single",
    max_block_bytes: float = 512e6,
    workers: int | None = None,
) -> SpectralMatrix:
    """Welch estimate of the one-sided cross spectral-density matrix, streamed.

    Parameters
    ----------
    data : ndarray, shape (n_channels, n_samples), or iterable of chunks
        Real samples (unit, e.g. m/s^2), time on the last axis; NaN marks a
        missing sample. A memory-mapped array is read block by block. An
        iterable yields chunks ``(n_channels, m)`` or ``(chunk, valid_chunk)``
        tuples, consecutive in time (chunks may have any length).
    sample_rate_hz : float
        Input sample rate (Hz).
    valid : ndarray of bool, shape (n_channels, n_samples) or (n_samples,), optional
        False marks a missing sample (arrays only).
    segment_length : int
        Samples per Welch segment, at the decimated rate (default 16384).
    overlap : float
        Overlap fraction in [0, 1) (default 0.5; ``noverlap = floor(overlap N)``).
    window : str or tuple
        Any :func:`scipy.signal.get_window` window (default ``"hann"``, periodic).
    detrend : {"linear", "constant", "none"}
        Per-segment detrending (default ``"linear"``).
    band : (float, float), optional
        Keep only the lines in ``[band[0], band[1]]`` Hz (saves memory and time).
    decimate : int, optional
        Integer decimation factor applied first (anti-alias filter
        :func:`anti_alias_sos`, streamed; the filter's settle time after a
        missing sample is marked missing too).
    exclude : sequence of (int, int), optional
        Input-sample intervals ``[start, stop)`` to leave out (e.g. transits).
    placement : {"grid", "stretch"}
        Where segments go. ``"grid"`` (default): one hop grid over the whole
        record (as :func:`scipy.signal.csd`), dropping every segment that
        touches a missing sample or an excluded interval. ``"stretch"``: each
        valid stretch (run of samples between missing samples and excluded
        intervals) gets its own hop grid from its first sample,
        ``floor((L - N) / hop) + 1`` segments, plus one segment right-aligned
        on the gap that ends the stretch when the grid leaves a tail and that
        segment overlaps the previous one by at most 75 %; a stretch ending at
        the record end gets no extra segment, so without gaps both placements
        are identical. With gaps every ~20 s (cabin transits) this uses more
        of the record, but every segment then sits at the same phase of the
        transit cycle (see the oma3 report: on the 20-minute end-to-end dump
        it did not improve the 13-16 Hz cluster).
        The counts ``n_segments_skipped`` / ``n_segments_excluded`` always
        refer to the positions of the record-wide grid that touch a missing
        sample / an excluded interval.
    n_blocks : int
        If > 0, also return the estimate of each of ``n_blocks`` consecutive
        parts of the record (needs the record length: arrays, or
        ``block_samples`` for iterators).
    block_samples : int, optional
        Input samples per block (overrides the split from ``n_blocks``).
    precision : {"single", "double"}
        FFT and per-block product precision; accumulation is always double.
    max_block_bytes : float
        Memory budget of one block of segments in flight (bytes).
    workers : int, optional
        Threads for :func:`scipy.fft.rfft` (default: all cores).

    Returns
    -------
    SpectralMatrix

    Raises
    ------
    ValueError
        On bad parameters, shape mismatches, or when no segment could be used
        (record shorter than one segment, or every segment touches a gap).
    """
    fs_in = float(sample_rate_hz)
    if not np.isfinite(fs_in) or fs_in <= 0:
        raise ValueError(f"sample_rate_hz must be > 0, got {sample_rate_hz}")
    q = 1 if decimate in (None, 0, 1) else int(decimate)
    if q < 1 or (decimate is not None and int(decimate) != decimate):
        raise ValueError(f"decimate must be a positive integer, got {decimate}")
    fs = fs_in / q
    nseg = int(segment_length)
    if nseg < 8:
        raise ValueError(f"segment_length must be >= 8 samples, got {segment_length}")
    if not 0 <= overlap < 1:
        raise ValueError(f"overlap must be in [0, 1), got {overlap}")
    noverlap = int(overlap * nseg)
    step = nseg - noverlap
    if detrend is False or detrend is None:
        detrend = "none"
    if detrend not in _DETRENDS:
        raise ValueError(f"detrend must be one of {_DETRENDS}, got {detrend!r}")
    if precision not in ("single", "double"):
        raise ValueError(f"precision must be 'single' or 'double', got {precision!r}")
    if placement not in ("grid", "stretch"):
        raise ValueError(f"placement must be 'grid' or 'stretch', got {placement!r}")
    by_stretch = placement == "stretch"
    win = signal.get_window(window, nseg).astype(np.float64)
    freqs_all = sfft.rfftfreq(nseg, 1.0 / fs)
    if band is not None:
        lo, hi = float(band[0]), float(band[1])
        if not (lo < hi):
            raise ValueError(f"band must be (low, high) with low < high, got {band}")
        sel = np.nonzero((freqs_all >= lo) & (freqs_all <= hi))[0]
        if sel.size == 0:
            raise ValueError(
                f"no frequency line in band {band} Hz (resolution {fs / nseg:.4g} Hz, Nyquist {fs / 2:.4g} Hz)"
            )
        sel_slice = slice(int(sel[0]), int(sel[-1]) + 1)
    else:
        sel_slice = slice(0, freqs_all.size)
    freqs = freqs_all[sel_slice]
    n_f = freqs.size
    # One-sided density scaling, as scipy.signal.csd.
    scale = np.full(freqs_all.size, 2.0 / (fs * np.sum(win**2)))
    scale[0] /= 2
    if nseg % 2 == 0:
        scale[-1] /= 2
    scale = scale[sel_slice]
    cdtype = np.complex64 if precision == "single" else np.complex128
    rdtype = np.float32 if precision == "single" else np.float64

    chunks, n_total = _as_chunks(data, valid, max(4 * nseg * q, 1 << 18))
    if n_blocks and n_blocks > 0 and block_samples is None:
        if n_total is None:
            raise ValueError("n_blocks with an iterator of chunks needs block_samples")
        block_samples = int(np.ceil(n_total / n_blocks))
    nb = 0
    if block_samples is not None:
        nb = int(n_blocks) if n_blocks else 0
        if nb <= 0:
            raise ValueError("block_samples given without n_blocks")
        block_samples = int(block_samples)
    excl = np.zeros((0, 2), dtype=np.int64)
    if exclude:
        excl = np.asarray(exclude, dtype=np.int64).reshape(-1, 2)
        if np.any(excl[:, 1] < excl[:, 0]):
            raise ValueError("exclude intervals must be (start, stop) with start <= stop")
        # To the analysed rate; widen so that any touched input sample counts.
        excl = np.column_stack([excl[:, 0] // q, -(-excl[:, 1] // q)])

    acc = None
    blocks = None
    block_counts = np.zeros(max(nb, 1), dtype=np.int64)
    p4 = None
    n_used = n_skipped = n_excluded = 0
    covered = 0
    cover_end = -1
    n_ch = None
    seen_in = 0
    dec = None
    buf = None
    buf_bad = None
    g0 = 0  # global (analysed-rate) index of buf[:, 0]
    grid_next = 0  # next start of the record-wide grid, for the counts (analysed rate)
    scan = 0  # samples before this have been classified (analysed rate)
    stretch_start: int | None = None  # first sample of the current valid stretch (None: in a gap)
    s_next = 0  # next segment start in the current stretch (analysed rate)
    last_start: int | None = None  # last segment start in the current stretch

    # Detrending is done in the frequency domain: FFT(w (x - a - b t)) =
    # FFT(w x) - a FFT(w) - b FFT(w t), with the least-squares a, b of each
    # segment; FFT(w) and FFT(w t) are smooth, so only their first K lines matter.
    tc = np.arange(nseg) - (nseg - 1) / 2.0
    tt = float(tc @ tc)
    w0 = sfft.rfft(win)
    w1 = sfft.rfft(win * tc)
    mag = np.maximum(np.abs(w0), np.abs(w1))
    k_det = int(np.nonzero(mag > 1e-10 * mag.max())[0][-1]) + 1
    w0 = w0[:k_det].astype(cdtype)
    w1 = w1[:k_det].astype(cdtype)
    win_r = win.astype(rdtype)
    tc_r = (tc / tt).astype(rdtype)

    n_threads = (os.cpu_count() or 1) if workers in (None, -1) else max(1, int(workers))
    pool = ThreadPoolExecutor(n_threads) if n_threads > 1 else None
    line_step = 256

    # Per-thread work buffers, reused across blocks: fresh large arrays would be
    # mmap-ed and page-faulted again for every block, and concurrent page faults
    # of two threads serialise in the kernel (measured 3x slower).
    workspace: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def _spectra(slot: int, seg_starts: np.ndarray) -> np.ndarray:
        """Windowed, detrended spectra (b, n_ch, n_f) of the segments at these buffer offsets."""
        k = seg_starts.size
        ws = workspace.get(slot)
        if ws is None or ws[0].shape[0] < k:
            ws = (np.empty((k, n_ch, nseg), dtype=rdtype), np.empty((k, n_ch, n_f), dtype=cdtype))
            workspace[slot] = ws
        segs, out = ws[0][:k], ws[1][:k]
        for j, s0 in enumerate(seg_starts):
            segs[j] = buf[:, s0 : s0 + nseg]
        if detrend != "none":
            mean = segs.mean(axis=-1, dtype=np.float64).astype(rdtype)
            slope = segs @ tc_r if detrend == "linear" else None
        segs *= win_r
        # Small FFT batches: their outputs come from the heap, not fresh mmaps.
        sub = max(1, int(8e6 // (n_ch * (nseg // 2 + 1) * np.dtype(cdtype).itemsize)))
        for j0 in range(0, k, sub):
            j1 = min(k, j0 + sub)
            spec = sfft.rfft(segs[j0:j1], axis=-1, workers=1)
            if detrend != "none":
                spec[..., :k_det] -= mean[j0:j1, :, None] * w0
                if slope is not None:
                    spec[..., :k_det] -= slope[j0:j1, :, None] * w1
            out[j0:j1] = spec[..., sel_slice]
        return out

    def _products(parts: list, groups: list, lo: int, hi: int) -> None:
        """Accumulate X^H X and |X|^4 for lines [lo, hi) (disjoint per thread)."""
        with single_thread_blas():
            for l0 in range(lo, hi, line_step):
                l1 = min(hi, l0 + line_step)
                xt = np.concatenate([sp_[..., l0:l1] for sp_ in parts], axis=0)
                xt = np.ascontiguousarray(xt.transpose(2, 0, 1))  # (lines, b, n_ch)
                pw = np.square(xt.real)
                pw += np.square(xt.imag)
                p4[l0:l1] += np.einsum("fbc,fbc->fc", pw, pw)
                del pw
                for bidx, m in groups:
                    part = xt if m is None else xt[:, m, :]
                    prod = np.matmul(part.conj().swapaxes(1, 2), part)
                    acc[l0:l1] += prod
                    if bidx is not None:
                        blocks[bidx, l0:l1] += prod

    def _run(fn, args_list):
        if pool is None or len(args_list) == 1:
            return [fn(*a) for a in args_list]
        return [f.result() for f in [pool.submit(fn, *a) for a in args_list]]

    def process(starts: np.ndarray) -> None:
        nonlocal n_used, covered, cover_end
        csize = np.dtype(cdtype).itemsize
        per_seg = n_ch * (nseg * np.dtype(rdtype).itemsize + (nseg // 2 + 1) * csize * 2)
        # Blocks of b segments: b * n_ch of about 1800 keeps the per-line products
        # (n_ch x b x n_ch) efficient and amortises the accumulation; bounded in memory.
        bsz = int(max(1, min(128, max(16, 1800 // n_ch), max_block_bytes // per_seg)))
        for k0 in range(0, starts.size, bsz):
            st = starts[k0 : k0 + bsz]
            offs = st - g0
            halves = [h for h in np.array_split(offs, min(n_threads, offs.size)) if h.size]
            parts = _run(_spectra, [(i, h) for i, h in enumerate(halves)])
            if nb:
                bid = np.minimum((st * q) // block_samples, nb - 1)
                groups = []
                for bb in np.unique(bid):
                    m = bid == bb
                    groups.append((int(bb), None if m.all() else np.nonzero(m)[0]))
                    block_counts[bb] += int(m.sum())
            else:
                groups = [(None, None)]
            edges = np.linspace(0, n_f, n_threads + 1).astype(int)
            _run(_products, [(parts, groups, int(edges[i]), int(edges[i + 1])) for i in range(n_threads) if edges[i + 1] > edges[i]])
            del parts
            n_used += st.size
            for s in st:
                covered += (s + nseg) - max(s, cover_end)
                cover_end = s + nseg

    blas_guard = single_thread_blas()
    blas_guard.__enter__()
    try:
        for x, v in chunks:
            if n_ch is None:
                n_ch = x.shape[0]
                if n_ch < 1:
                    raise ValueError("data has no channel")
                acc = np.zeros((n_f, n_ch, n_ch), dtype=np.complex128)
                p4 = np.zeros((n_f, n_ch))
                if nb:
                    blocks = np.zeros((nb, n_f, n_ch, n_ch), dtype=np.complex128)
                if q > 1:
                    dec = _Decimator(q, n_ch)
            elif x.shape[0] != n_ch:
                raise ValueError(f"chunk at input sample {seen_in} has {x.shape[0]} channels, expected {n_ch}")
            if v is not None and v.shape[0] not in (1, n_ch):
                raise ValueError(f"valid mask at input sample {seen_in} has {v.shape[0]} rows, expected {n_ch}")
            seen_in += x.shape[1]
            bad = _bad_samples(x, v)
            if dec is not None:
                x, bad = dec(x, bad)
            if buf is None or buf.shape[1] == 0:
                buf, buf_bad = x, bad
            else:
                buf = np.concatenate([buf, np.asarray(x, dtype=buf.dtype)], axis=1)
                buf_bad = np.concatenate([buf_bad, bad])
            end = g0 + buf.shape[1]
            # Counts: positions of the fixed record-wide hop grid (as scipy's)
            # that touch an excluded interval or a missing sample.
            if grid_next + nseg <= end:
                n_new = (end - nseg - grid_next) // step + 1
                gs = grid_next + step * np.arange(n_new, dtype=np.int64)
                cs = np.concatenate([[0], np.cumsum(buf_bad, dtype=np.int64)])
                nbad = cs[gs - g0 + nseg] - cs[gs - g0]
                if excl.shape[0]:
                    hit = ((gs[:, None] < excl[None, :, 1]) & (gs[:, None] + nseg > excl[None, :, 0])).any(axis=1)
                else:
                    hit = np.zeros(gs.size, dtype=bool)
                n_excluded += int(hit.sum())
                n_skipped += int(((nbad > 0) & ~hit).sum())
                grid_next = int(gs[-1]) + step
                if not by_stretch:
                    ok = gs[~hit & (nbad == 0)]
                    if ok.size:
                        process(ok)
            # Placement: each valid stretch (between missing samples and
            # excluded intervals) gets its own hop grid from its first sample,
            # plus one segment right-aligned on a gap when the grid leaves a
            # tail; without any gap this is exactly the record-wide grid.
            if not by_stretch:
                scan = end
            blocked = buf_bad
            if by_stretch and excl.shape[0]:
                blocked = buf_bad.copy()
                for a, b in excl[(excl[:, 0] < end) & (excl[:, 1] > g0)]:
                    blocked[max(a, g0) - g0 : min(b, end) - g0] = True
            new_starts = []
            pos = scan
            if by_stretch:
                blk_at = np.flatnonzero(blocked) + g0
                free_at = np.flatnonzero(~blocked) + g0
            while by_stretch and pos < end:
                if stretch_start is None:
                    i = int(np.searchsorted(free_at, pos))
                    if i == free_at.size:
                        break
                    stretch_start = int(free_at[i])
                    s_next = stretch_start
                    last_start = None
                    pos = stretch_start
                i = int(np.searchsorted(blk_at, pos))
                stop = end if i == blk_at.size else int(blk_at[i])
                if s_next + nseg <= stop:
                    k = (stop - nseg - s_next) // step + 1
                    new_starts.append(s_next + step * np.arange(k, dtype=np.int64))
                    last_start = int(new_starts[-1][-1])
                    s_next = last_start + step
                if i == blk_at.size:
                    break
                if last_start is not None and stop - nseg > last_start and (
                    last_start + 2 * nseg - stop <= _MAX_TAIL_OVERLAP * nseg
                ):
                    new_starts.append(np.array([stop - nseg], dtype=np.int64))
                stretch_start = None
                pos = stop
            scan = end
            if new_starts:
                process(np.concatenate(new_starts))
            keep = grid_next
            if by_stretch and stretch_start is not None:
                keep = min(keep, last_start if last_start is not None else stretch_start)
            keep = max(min(keep, end), g0)
            # Own the (short) leftover: a reader may reuse its chunk buffer, and a
            # view would keep the whole chunk alive.
            buf = buf[:, keep - g0 :].copy()
            buf_bad = buf_bad[keep - g0 :].copy()
            g0 = keep
    finally:
        if pool is not None:
            pool.shutdown()
        blas_guard.__exit__(None, None, None)
    if n_ch is None:
        raise ValueError("data is empty: no chunk received")
    n_work = -(-seen_in // q)
    if n_used == 0:
        if n_work < nseg:
            raise ValueError(
                f"record too short: {n_work} samples at {fs:g} Hz, fewer than one segment of {nseg}"
            )
        raise ValueError(
            f"no usable segment: {n_skipped} touch missing samples, {n_excluded} touch excluded intervals"
        )
    matrix = acc * (scale / n_used)[:, None, None]
    den = (np.real(np.einsum("fii->fi", acc)) / n_used) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        sk = np.where(den > 0, p4 / n_used / np.where(den > 0, den, 1.0) - 2.0, np.nan)
    bm = None
    bc = None
    if nb:
        bc = block_counts[:nb].copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            bm = blocks * (scale[None, :, None, None] / np.where(bc > 0, bc, np.nan)[:, None, None, None])
    return SpectralMatrix(
        frequencies_hz=freqs,
        matrix=matrix,
        sample_rate_hz=fs,
        input_sample_rate_hz=fs_in,
        segment_length=nseg,
        overlap=float(overlap),
        window=str(window),
        detrend=str(detrend),
        decimate=q,
        n_segments_used=n_used,
        n_segments_skipped=n_skipped,
        n_segments_excluded=n_excluded,
        n_samples=seen_in,
        n_samples_used=min(seen_in, covered * q),
        block_matrices=bm,
        block_segments=bc,
        spectral_kurtosis=sk,
    )
