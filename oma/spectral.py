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

Stages of :func:`spectral_matrix`: :func:`welch_settings` checks the
parameters and derives the window, lines and scaling; a :class:`SegmentPlanner`
decides, chunk by chunk, which segments to average (gaps, exclusions,
placement) and counts those left out; the segments' windowed, detrended
spectra are computed in blocks; a :class:`SpectralAccumulator` holds the
running sums (whole record and per block) and turns them into densities.

Speed: blocks of segments are transformed in parallel threads and the
per-line products ``X^H X`` are split over the cores by frequency line, with
BLAS set to one thread for the duration of the call (process-wide,
restored afterwards; see :mod:`oma.blas`): threaded BLAS on thousands of tiny
products was measured 2x slower and erratic on the 2-core machine.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np
import scipy.fft as sfft
from scipy import signal

from oma.blas import single_thread_blas

#: channels x samples: an ndarray, or anything that slices like one (numpy.memmap, sensors' lazy arrays),
#: read block by block
Array2D = Any

__all__ = ["SpectralMatrix", "spectral_matrix", "DEFAULT_SEGMENT_LENGTH", "WelchSettings", "welch_settings",
           "SegmentPlanner", "SpectralAccumulator"]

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


def _array_like(data):
    """``data`` itself if it is read by slices without conversion: a numpy array (memmap
    included) or a 2-D array-like with ``ndim``, ``shape``, ``dtype`` and ``__getitem__``
    (e.g. ``sensors.lazy.LazyArray``, which decodes only the columns sliced); else ``np.asarray(data)``."""
    if isinstance(data, np.ndarray):
        return data
    if getattr(data, "ndim", None) == 2 and hasattr(data, "shape") and hasattr(data, "dtype") \
            and hasattr(data, "__getitem__") and not isinstance(data, Iterator):
        return data
    return np.asarray(data)


def _as_chunks(
    data, valid, chunk: int
) -> tuple[Iterator[tuple[np.ndarray, np.ndarray | None]], int | None]:
    """Normalise the input to an iterator of (chunk (n_ch, m), valid (m,) or None)."""
    if isinstance(data, np.ndarray) or hasattr(data, "__array__") and not isinstance(data, Iterator):
        arr = _array_like(data)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2:
            raise ValueError(f"data must be (n_channels, n_samples), got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
            raise ValueError(f"data must be real numbers, got dtype {arr.dtype}")
        n = arr.shape[1]
        v = None
        if valid is not None:
            v = _array_like(valid)
            if v.dtype != bool:
                v = np.asarray(v, dtype=bool)
            if v.ndim == 1:
                v = v[None, :]
            if v.shape[-1] != n or v.shape[0] not in (1, arr.shape[0]):
                raise ValueError(f"valid mask shape {np.shape(valid)} does not match data shape {arr.shape}")

        def gen():
            for i in range(0, n, chunk):
                # data before valid: a lazy source decodes the pair once
                x = np.asarray(arr[:, i : i + chunk])
                yield x, (None if v is None else np.asarray(v[:, i : i + chunk]))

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


@dataclass(frozen=True)
class WelchSettings:
    """The checked settings of one Welch estimate (what :func:`spectral_matrix` validates first).

    Attributes
    ----------
    input_sample_rate_hz, sample_rate_hz : float
        Rate of the input samples and of the analysed (decimated) ones (Hz).
    decimate : int
        Decimation factor (1 = none).
    segment_length, step : int
        Samples per segment and between segment starts (analysed rate).
    detrend : {"linear", "constant", "none"}
    window : ndarray, shape (segment_length,)
        The window, float64.
    lines : slice
        The kept lines of the one-sided FFT.
    frequencies_hz : ndarray, shape (n_f,)
    scale : ndarray, shape (n_f,)
        One-sided density scaling of ``X^H X`` per kept line (1/Hz per window power), as :func:`scipy.signal.csd`.
    precision : {"single", "double"}
    placement : {"grid", "stretch"}
        Where the segments go (:class:`SegmentPlanner`).
    """

    input_sample_rate_hz: float
    sample_rate_hz: float
    decimate: int
    segment_length: int
    step: int
    detrend: str
    window: np.ndarray
    lines: slice
    frequencies_hz: np.ndarray
    scale: np.ndarray
    precision: str
    placement: str = "grid"

    @property
    def complex_dtype(self) -> type:
        return np.complex64 if self.precision == "single" else np.complex128

    @property
    def real_dtype(self) -> type:
        return np.float32 if self.precision == "single" else np.float64

    @property
    def n_lines(self) -> int:
        return int(self.frequencies_hz.size)


def welch_settings(sample_rate_hz: float, *, segment_length: int = DEFAULT_SEGMENT_LENGTH, overlap: float = 0.5,
                   window: str | tuple = "hann", detrend: str | bool | None = "linear",
                   band: tuple[float, float] | None = None, decimate: int | None = None,
                   precision: str = "single", placement: str = "grid") -> WelchSettings:
    """Check the Welch parameters of :func:`spectral_matrix` and derive the window, lines and scaling.

    Raises
    ------
    ValueError
        Naming the parameter at fault.
    """
    fs_in = float(sample_rate_hz)
    if not np.isfinite(fs_in) or fs_in <= 0:
        raise ValueError(f"sample_rate_hz must be > 0, got {sample_rate_hz}")
    q = 1 if decimate in (None, 0, 1) else int(decimate)  # type: ignore[arg-type]
    if q < 1 or (decimate is not None and int(decimate) != decimate):
        raise ValueError(f"decimate must be a positive integer, got {decimate}")
    fs = fs_in / q
    nseg = int(segment_length)
    if nseg < 8:
        raise ValueError(f"segment_length must be >= 8 samples, got {segment_length}")
    if not 0 <= overlap < 1:
        raise ValueError(f"overlap must be in [0, 1), got {overlap}")
    step = nseg - int(overlap * nseg)
    if detrend is False or detrend is None:
        detrend = "none"
    if detrend not in _DETRENDS:
        raise ValueError(f"detrend must be one of {_DETRENDS}, got {detrend!r}")
    if precision not in ("single", "double"):
        raise ValueError(f"precision must be 'single' or 'double', got {precision!r}")
    if placement not in ("grid", "stretch"):
        raise ValueError(f"placement must be 'grid' or 'stretch', got {placement!r}")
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
        lines = slice(int(sel[0]), int(sel[-1]) + 1)
    else:
        lines = slice(0, freqs_all.size)
    # One-sided density scaling, as scipy.signal.csd.
    scale = np.full(freqs_all.size, 2.0 / (fs * np.sum(win**2)))
    scale[0] /= 2
    if nseg % 2 == 0:
        scale[-1] /= 2
    return WelchSettings(fs_in, fs, q, nseg, step, str(detrend), win, lines, freqs_all[lines], scale[lines],
                         precision, placement)


class SegmentPlanner:
    """Which Welch segments to average, decided as the samples stream in.

    Fed the missing-sample mask of the buffered samples after every chunk
    (:meth:`plan`), it returns the starts of the segments that became
    complete, counts the positions of the record-wide hop grid that touch a
    missing sample or an excluded interval, and says from which sample on the
    buffer is still needed (:meth:`first_needed`). Indices are samples at the
    analysed rate from the start of the record.

    ``placement="grid"``: the positions of the record-wide grid (as
    :func:`scipy.signal.csd`) that touch neither a missing sample nor an
    excluded interval. ``placement="stretch"``: each valid stretch (between
    missing samples and excluded intervals) gets its own hop grid from its
    first sample, plus one segment right-aligned on the gap that ends it when
    the grid leaves a tail and that segment overlaps the previous one by at
    most 75 %; a stretch ending at the record end gets no extra segment.

    Parameters
    ----------
    segment_length, step : int
        Samples per segment and between segment starts.
    exclude : ndarray of int, shape (n_intervals, 2)
        ``[start, stop)`` intervals to leave out (analysed rate).
    placement : {"grid", "stretch"}
    """

    def __init__(self, segment_length: int, step: int, exclude: np.ndarray, placement: str = "grid") -> None:
        if placement not in ("grid", "stretch"):
            raise ValueError(f"placement must be 'grid' or 'stretch', got {placement!r}")
        self.nseg = int(segment_length)
        self.step = int(step)
        self.exclude = np.asarray(exclude, dtype=np.int64).reshape(-1, 2)
        self.by_stretch = placement == "stretch"
        #: grid positions left out: touching a missing sample (and no excluded interval) / an excluded interval
        self.n_skipped = 0
        self.n_excluded = 0
        self._grid_next = 0  # next start of the record-wide grid
        self._stretch_start: int | None = None  # first sample of the current valid stretch (None: in a gap)
        self._s_next = 0  # next segment start in the current stretch
        self._last_start: int | None = None  # last segment start in the current stretch
        self._scan = 0  # samples before this have been placed

    def plan(self, bad: np.ndarray, first: int) -> np.ndarray:
        """Starts of the segments that the buffered samples ``[first, first + bad.size)`` complete.

        Parameters
        ----------
        bad : ndarray of bool, shape (n_buffered,)
            Missing samples of the buffer; it starts at or before
            :meth:`first_needed` of the previous call.
        first : int
            Index of ``bad[0]``.

        Returns
        -------
        ndarray of int, shape (n_segments,)
            Segment starts, ascending, each new.
        """
        end = first + bad.size
        nseg, step, excl = self.nseg, self.step, self.exclude
        starts = np.zeros(0, dtype=np.int64)
        # Counts: positions of the fixed record-wide hop grid (as scipy's)
        # that touch an excluded interval or a missing sample.
        if self._grid_next + nseg <= end:
            n_new = (end - nseg - self._grid_next) // step + 1
            gs = self._grid_next + step * np.arange(n_new, dtype=np.int64)
            cs = np.concatenate([[0], np.cumsum(bad, dtype=np.int64)])
            nbad = cs[gs - first + nseg] - cs[gs - first]
            if excl.shape[0]:
                hit = ((gs[:, None] < excl[None, :, 1]) & (gs[:, None] + nseg > excl[None, :, 0])).any(axis=1)
            else:
                hit = np.zeros(gs.size, dtype=bool)
            self.n_excluded += int(hit.sum())
            self.n_skipped += int(((nbad > 0) & ~hit).sum())
            self._grid_next = int(gs[-1]) + step
            if not self.by_stretch:
                starts = gs[~hit & (nbad == 0)]
        if self.by_stretch:
            starts = self._stretch_starts(bad, first, end)
        self._scan = end
        return starts

    def _stretch_starts(self, bad: np.ndarray, first: int, end: int) -> np.ndarray:
        """Each valid stretch its own hop grid, plus one segment right-aligned on the gap that ends it."""
        nseg, step, excl = self.nseg, self.step, self.exclude
        blocked = bad
        if excl.shape[0]:
            blocked = bad.copy()
            for a, b in excl[(excl[:, 0] < end) & (excl[:, 1] > first)]:
                blocked[max(a, first) - first : min(b, end) - first] = True
        new_starts = []
        pos = self._scan
        blk_at = np.flatnonzero(blocked) + first
        free_at = np.flatnonzero(~blocked) + first
        while pos < end:
            if self._stretch_start is None:
                i = int(np.searchsorted(free_at, pos))
                if i == free_at.size:
                    break
                self._stretch_start = int(free_at[i])
                self._s_next = self._stretch_start
                self._last_start = None
                pos = self._stretch_start
            i = int(np.searchsorted(blk_at, pos))
            stop = end if i == blk_at.size else int(blk_at[i])
            if self._s_next + nseg <= stop:
                k = (stop - nseg - self._s_next) // step + 1
                new_starts.append(self._s_next + step * np.arange(k, dtype=np.int64))
                self._last_start = int(new_starts[-1][-1])
                self._s_next = self._last_start + step
            if i == blk_at.size:
                break
            last = self._last_start
            if last is not None and stop - nseg > last and last + 2 * nseg - stop <= _MAX_TAIL_OVERLAP * nseg:
                new_starts.append(np.array([stop - nseg], dtype=np.int64))
            self._stretch_start = None
            pos = stop
        return np.concatenate(new_starts) if new_starts else np.zeros(0, dtype=np.int64)

    def first_needed(self, first: int, end: int) -> int:
        """The first buffered sample a later segment (or grid count) may still need, in ``[first, end]``."""
        keep = self._grid_next
        if self.by_stretch and self._stretch_start is not None:
            keep = min(keep, self._last_start if self._last_start is not None else self._stretch_start)
        return max(min(keep, end), first)


class _SegmentSpectra:
    """Windowed, detrended spectra of segments of the buffer, at the kept lines.

    Detrending is done in the frequency domain: FFT(w (x - a - b t)) =
    FFT(w x) - a FFT(w) - b FFT(w t), with the least-squares a, b of each
    segment; FFT(w) and FFT(w t) are smooth, so only their first K lines matter.
    """

    def __init__(self, welch: WelchSettings, n_ch: int) -> None:
        nseg = welch.segment_length
        cdtype, rdtype = welch.complex_dtype, welch.real_dtype
        self.welch = welch
        self.n_ch = n_ch
        tc: np.ndarray = np.arange(nseg) - (nseg - 1) / 2.0
        tt = float(tc @ tc)
        w0 = sfft.rfft(welch.window)
        w1 = sfft.rfft(welch.window * tc)
        mag = np.maximum(np.abs(w0), np.abs(w1))
        self.k_det = int(np.nonzero(mag > 1e-10 * mag.max())[0][-1]) + 1
        self.w0 = w0[: self.k_det].astype(cdtype)
        self.w1 = w1[: self.k_det].astype(cdtype)
        self.win: np.ndarray = welch.window.astype(rdtype)
        self.tc: np.ndarray = (tc / tt).astype(rdtype)
        # Per-thread work buffers, reused across blocks: fresh large arrays would be
        # mmap-ed and page-faulted again for every block, and concurrent page faults
        # of two threads serialise in the kernel (measured 3x slower).
        self._workspace: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    @property
    def bytes_per_segment(self) -> int:
        """Memory of one segment in flight: its samples and two spectra."""
        w = self.welch
        rsize, csize = np.dtype(w.real_dtype).itemsize, np.dtype(w.complex_dtype).itemsize
        return self.n_ch * (w.segment_length * rsize + (w.segment_length // 2 + 1) * csize * 2)

    def __call__(self, slot: int, buf: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """Spectra (k, n_ch, n_f) of the segments at these buffer offsets (a view of ``slot``'s work buffer)."""
        w = self.welch
        nseg, cdtype, rdtype = w.segment_length, w.complex_dtype, w.real_dtype
        k = offsets.size
        ws = self._workspace.get(slot)
        if ws is None or ws[0].shape[0] < k:
            ws = (np.empty((k, self.n_ch, nseg), dtype=rdtype), np.empty((k, self.n_ch, w.n_lines), dtype=cdtype))
            self._workspace[slot] = ws
        segs, out = ws[0][:k], ws[1][:k]
        for j, s0 in enumerate(offsets):
            segs[j] = buf[:, s0 : s0 + nseg]
        slope = None
        if w.detrend != "none":
            mean = segs.mean(axis=-1, dtype=np.float64).astype(rdtype)
            slope = segs @ self.tc if w.detrend == "linear" else None
        segs *= self.win
        # Small FFT batches: their outputs come from the heap, not fresh mmaps.
        sub = max(1, int(8e6 // (self.n_ch * (nseg // 2 + 1) * np.dtype(cdtype).itemsize)))
        for j0 in range(0, k, sub):
            j1 = min(k, j0 + sub)
            spec = sfft.rfft(segs[j0:j1], axis=-1, workers=1)
            if w.detrend != "none":
                spec[..., : self.k_det] -= mean[j0:j1, :, None] * self.w0
                if slope is not None:
                    spec[..., : self.k_det] -= slope[j0:j1, :, None] * self.w1
            out[j0:j1] = spec[..., w.lines]
        return out


Runner = Callable[[Callable[..., Any], list[tuple]], list]


class SpectralAccumulator:
    """The running sums of a Welch estimate: ``X^H X`` (whole record and per block), ``|X|^4``, counts.

    Segments are added in blocks (:meth:`add`); the products of each block
    are split over threads by frequency line, so each thread adds to its own
    lines. :meth:`result` turns the sums into densities.

    Parameters
    ----------
    n_lines, n_channels : int
    n_blocks : int
        Disjoint parts of the record with their own sums (0: none).
    block_samples : int or None
        Input samples per block (with ``n_blocks``).
    decimate : int
        Input samples per analysed sample (block of a segment: its input start).
    segment_length : int
        Analysed samples per segment (for the covered samples).
    run : callable, optional
        ``run(fn, [args, ...])`` calls ``fn(*args)`` for each (in threads);
        default one after the other.
    n_threads : int
        Line ranges the products are split into.
    """

    #: lines per batched product: (lines, segments, channels) slices that stay in cache
    LINE_STEP = 256

    def __init__(self, n_lines: int, n_channels: int, *, n_blocks: int = 0, block_samples: int | None = None,
                 decimate: int = 1, segment_length: int, run: Runner | None = None, n_threads: int = 1) -> None:
        if n_blocks and not block_samples:
            raise ValueError("n_blocks > 0 needs block_samples")
        self.n_blocks = int(n_blocks)
        self.block_samples = block_samples
        self.decimate = int(decimate)
        self.nseg = int(segment_length)
        self.run: Runner = run or (lambda fn, args_list: [fn(*a) for a in args_list])
        self.n_threads = max(1, int(n_threads))
        self.cross = np.zeros((n_lines, n_channels, n_channels), dtype=np.complex128)
        self.fourth = np.zeros((n_lines, n_channels))
        self.blocks = (np.zeros((self.n_blocks, n_lines, n_channels, n_channels), dtype=np.complex128)
                       if self.n_blocks else None)
        self.block_counts = np.zeros(max(self.n_blocks, 1), dtype=np.int64)
        #: segments added, and analysed samples covered by at least one of them
        self.n_segments = 0
        self.covered = 0
        self._cover_end = -1

    def add(self, parts: Sequence[np.ndarray], starts: np.ndarray) -> None:
        """Add a block of segments.

        Parameters
        ----------
        parts : sequence of ndarray, shape (k_i, n_channels, n_lines), complex
            Their spectra, in the order of ``starts`` (split as they were computed).
        starts : ndarray of int, shape (sum k_i,)
            Their starts (analysed samples), ascending.
        """
        groups: list[tuple[int | None, np.ndarray | None]]
        if self.n_blocks:
            assert self.block_samples is not None
            bid = np.minimum((starts * self.decimate) // self.block_samples, self.n_blocks - 1)
            groups = []
            for bb in np.unique(bid):
                m = bid == bb
                groups.append((int(bb), None if m.all() else np.nonzero(m)[0]))
                self.block_counts[bb] += int(m.sum())
        else:
            groups = [(None, None)]
        n_f = self.cross.shape[0]
        edges = np.linspace(0, n_f, self.n_threads + 1).astype(int)
        self.run(self._products, [(parts, groups, int(edges[i]), int(edges[i + 1]))
                                  for i in range(self.n_threads) if edges[i + 1] > edges[i]])
        self.n_segments += starts.size
        for s in starts:
            self.covered += (s + self.nseg) - max(s, self._cover_end)
            self._cover_end = s + self.nseg

    def _products(self, parts: Sequence[np.ndarray], groups: list, lo: int, hi: int) -> None:
        """Accumulate X^H X and |X|^4 for lines [lo, hi) (disjoint per thread)."""
        with single_thread_blas():
            for l0 in range(lo, hi, self.LINE_STEP):
                l1 = min(hi, l0 + self.LINE_STEP)
                xt = np.concatenate([sp_[..., l0:l1] for sp_ in parts], axis=0)
                xt = np.ascontiguousarray(xt.transpose(2, 0, 1))  # (lines, b, n_ch)
                pw = np.square(xt.real)
                pw += np.square(xt.imag)
                self.fourth[l0:l1] += np.einsum("fbc,fbc->fc", pw, pw)
                del pw
                for bidx, m in groups:
                    part = xt if m is None else xt[:, m, :]
                    prod = np.matmul(part.conj().swapaxes(1, 2), part)
                    self.cross[l0:l1] += prod
                    if bidx is not None:
                        self.blocks[bidx, l0:l1] += prod  # type: ignore[index]

    def result(self, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """``(matrix, spectral_kurtosis, block_matrices, block_segments)`` from the sums (see :class:`SpectralMatrix`).

        Parameters
        ----------
        scale : ndarray, shape (n_lines,)
            Density scaling per line (:attr:`WelchSettings.scale`).
        """
        n_used = self.n_segments
        matrix = self.cross * (scale / n_used)[:, None, None]
        den = (np.real(np.einsum("fii->fi", self.cross)) / n_used) ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            sk = np.where(den > 0, self.fourth / n_used / np.where(den > 0, den, 1.0) - 2.0, np.nan)
        bm = None
        bc = None
        if self.n_blocks:
            bc = self.block_counts[: self.n_blocks].copy()
            with np.errstate(invalid="ignore", divide="ignore"):
                bm = self.blocks * (scale[None, :, None, None]  # type: ignore[operator]
                                    / np.where(bc > 0, bc, np.nan)[:, None, None, None])
        return matrix, sk, bm, bc


@contextmanager
def _thread_runner(n_threads: int) -> Iterator[Runner]:
    """``run(fn, args_list)``: the calls on a pool of ``n_threads`` (inline with one thread or one call)."""
    pool = ThreadPoolExecutor(n_threads) if n_threads > 1 else None

    def run(fn: Callable[..., Any], args_list: list[tuple]) -> list:
        if pool is None or len(args_list) == 1:
            return [fn(*a) for a in args_list]
        return [f.result() for f in [pool.submit(fn, *a) for a in args_list]]

    try:
        yield run
    finally:
        if pool is not None:
            pool.shutdown()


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
    welch = welch_settings(sample_rate_hz, segment_length=segment_length, overlap=overlap, window=window,
                           detrend=detrend, band=band, decimate=decimate, precision=precision, placement=placement)
    q, nseg = welch.decimate, welch.segment_length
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
    planner = SegmentPlanner(nseg, welch.step, excl, placement)
    n_threads = (os.cpu_count() or 1) if workers in (None, -1) else max(1, int(workers))  # type: ignore[arg-type]

    with single_thread_blas(), _thread_runner(n_threads) as run:
        acc, n_seen = _stream(chunks, welch, planner, run, n_threads, nb, block_samples, max_block_bytes)
    n_work = -(-n_seen // q)
    if acc is None:
        raise ValueError("data is empty: no chunk received")
    if acc.n_segments == 0:
        if n_work < nseg:
            raise ValueError(
                f"record too short: {n_work} samples at {welch.sample_rate_hz:g} Hz, fewer than one segment of {nseg}"
            )
        raise ValueError(
            f"no usable segment: {planner.n_skipped} touch missing samples, "
            f"{planner.n_excluded} touch excluded intervals"
        )
    matrix, sk, bm, bc = acc.result(welch.scale)
    return SpectralMatrix(
        frequencies_hz=welch.frequencies_hz,
        matrix=matrix,
        sample_rate_hz=welch.sample_rate_hz,
        input_sample_rate_hz=welch.input_sample_rate_hz,
        segment_length=nseg,
        overlap=float(overlap),
        window=str(window),
        detrend=welch.detrend,
        decimate=q,
        n_segments_used=acc.n_segments,
        n_segments_skipped=planner.n_skipped,
        n_segments_excluded=planner.n_excluded,
        n_samples=n_seen,
        n_samples_used=min(n_seen, acc.covered * q),
        block_matrices=bm,
        block_segments=bc,
        spectral_kurtosis=sk,
    )


def _stream(chunks: Iterator[tuple[np.ndarray, np.ndarray | None]], welch: WelchSettings, planner: SegmentPlanner,
            run: Runner, n_threads: int, n_blocks: int, block_samples: int | None,
            max_block_bytes: float) -> tuple[SpectralAccumulator | None, int]:
    """Decimate, buffer, place and accumulate the chunks; the accumulator (None: no chunk) and the input samples."""
    q, nseg = welch.decimate, welch.segment_length
    acc: SpectralAccumulator | None = None
    spectra: _SegmentSpectra | None = None
    dec: _Decimator | None = None
    n_ch = 0
    seen_in = 0
    buf = np.zeros((0, 0))
    buf_bad = np.zeros(0, dtype=bool)
    g0 = 0  # global (analysed-rate) index of buf[:, 0]
    for x, v in chunks:
        if acc is None:
            n_ch = x.shape[0]
            if n_ch < 1:
                raise ValueError("data has no channel")
            acc = SpectralAccumulator(welch.n_lines, n_ch, n_blocks=n_blocks, block_samples=block_samples,
                                      decimate=q, segment_length=nseg, run=run, n_threads=n_threads)
            spectra = _SegmentSpectra(welch, n_ch)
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
        if buf.shape[1] == 0:
            buf, buf_bad = x, bad
        else:
            buf = np.concatenate([buf, np.asarray(x, dtype=buf.dtype)], axis=1)
            buf_bad = np.concatenate([buf_bad, bad])
        end = g0 + buf.shape[1]
        starts = planner.plan(buf_bad, g0)
        if starts.size:
            assert spectra is not None
            # Blocks of b segments: b * n_ch of about 1800 keeps the per-line products
            # (n_ch x b x n_ch) efficient and amortises the accumulation; bounded in memory.
            bsz = int(max(1, min(128, max(16, 1800 // n_ch), max_block_bytes // spectra.bytes_per_segment)))
            for k0 in range(0, starts.size, bsz):
                st = starts[k0 : k0 + bsz]
                offs = st - g0
                halves = [h for h in np.array_split(offs, min(n_threads, offs.size)) if h.size]
                parts = run(spectra, [(i, buf, h) for i, h in enumerate(halves)])
                acc.add(parts, st)
                del parts
        keep = planner.first_needed(g0, end)
        # Own the (short) leftover: a reader may reuse its chunk buffer, and a
        # view would keep the whole chunk alive.
        buf = buf[:, keep - g0 :].copy()
        buf_bad = buf_bad[keep - g0 :].copy()
        g0 = keep
    return acc, seen_in
