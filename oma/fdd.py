"""Frequency Domain Decomposition: singular spectra and peak picking.

The spectral matrix is Hermitian positive semi-definite at every line, so its
SVD is its eigen-decomposition; it is computed for all lines at once
(batched :func:`numpy.linalg.eigh`).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.signal import find_peaks

from ._blas import single_thread_blas
from .spectral import SpectralMatrix

__all__ = ["SingularSpectra", "Peak", "singular_spectra", "pick_peaks", "manual_peaks", "vector_mac", "sdof_bell"]


@dataclass(frozen=True)
class SingularSpectra:
    """Singular values and vectors of the spectral matrix at every line.

    Attributes
    ----------
    frequencies_hz : ndarray, shape (n_f,)
    values : ndarray, shape (n_f, n_channels)
        Singular values in decreasing order at each line (unit^2/Hz); column 0
        is the first SVD-PSD of the paper's Fig. 9.
    vectors : ndarray, shape (n_f, n_channels, n_channels), complex
        ``vectors[f, :, k]`` is the unit singular vector of ``values[f, k]``.
    sample_rate_hz : float
        Rate of the analysed samples (Hz).
    segment_length : int
        Welch segment length (samples); needed to undo the window's lag bias.
    window : str
        Welch window name.
    n_segments : int
        Segments averaged (sets the statistical floor of the estimate).
    """

    frequencies_hz: np.ndarray
    values: np.ndarray
    vectors: np.ndarray
    sample_rate_hz: float
    segment_length: int
    window: str = "hann"
    n_segments: int = 0

    def __post_init__(self) -> None:
        n_f = self.frequencies_hz.shape[0]
        if self.values.shape[0] != n_f or self.vectors.shape[0] != n_f:
            raise ValueError("frequencies, values and vectors disagree on the number of lines")
        if self.vectors.ndim != 3 or self.vectors.shape[1:] != (self.values.shape[1],) * 2:
            raise ValueError(f"vectors must be (n_f, n_ch, n_ch), got {self.vectors.shape}")

    @property
    def resolution_hz(self) -> float:
        """Line spacing (Hz)."""
        return self.sample_rate_hz / self.segment_length

    @property
    def first_line(self) -> int:
        """Index of ``frequencies_hz[0]`` on the full rfft grid of the segment."""
        return int(round(self.frequencies_hz[0] / self.resolution_hz))


@dataclass(frozen=True)
class Peak:
    """A candidate mode picked on a singular spectrum.

    Attributes
    ----------
    frequency_hz : float
        Frequency of the picked line (Hz).
    line : int
        Index into ``SingularSpectra.frequencies_hz``.
    singular_index : int
        0 when picked on the first singular value, 1 on the second.
    value : float
        Singular value at the line (unit^2/Hz).
    prominence_db : float
        Prominence of the peak on its singular spectrum (dB); NaN for manual picks.
    neighbour_mac : float
        Smallest MAC between the peak vector and the vectors of the same
        singular index at the adjacent lines.
    vector : ndarray, shape (n_channels,), complex
        Singular vector at the peak (the complex mode shape estimate).
    manual : bool
        True when requested by the user.
    """

    frequency_hz: float
    line: int
    singular_index: int
    value: float
    prominence_db: float
    neighbour_mac: float
    vector: np.ndarray
    manual: bool = False


def vector_mac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """MAC between unit vectors along the last axis (broadcasting), in [0, 1]."""
    num = np.abs(np.sum(np.conj(a) * b, axis=-1)) ** 2
    den = np.real(np.sum(np.conj(a) * a, axis=-1)) * np.real(np.sum(np.conj(b) * b, axis=-1))
    return num / np.where(den > 0, den, np.inf)


def singular_spectra(spectral: SpectralMatrix | np.ndarray, **meta) -> SingularSpectra:
    """SVD of the spectral matrix at every line (batched).

    Parameters
    ----------
    spectral : SpectralMatrix
        From :func:`oma.spectral.spectral_matrix`. A raw ndarray (n_f, n_ch, n_ch)
        is accepted with ``frequencies_hz=``, ``sample_rate_hz=`` and
        ``segment_length=`` keywords.

    Returns
    -------
    SingularSpectra
    """
    if isinstance(spectral, SpectralMatrix):
        m = spectral.matrix
        meta = dict(
            frequencies_hz=spectral.frequencies_hz,
            sample_rate_hz=spectral.sample_rate_hz,
            segment_length=spectral.segment_length,
            window=spectral.window,
            n_segments=spectral.n_segments_used,
        )
    else:
        m = np.asarray(spectral)
        missing = {"frequencies_hz", "sample_rate_hz", "segment_length"} - set(meta)
        if missing:
            raise ValueError(f"a raw spectral array needs keywords {sorted(missing)}")
    if m.ndim != 3 or m.shape[1] != m.shape[2]:
        raise ValueError(f"spectral matrix must be (n_f, n_ch, n_ch), got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError("spectral matrix has non-finite entries")
    # Hermitian PSD: eigh is the SVD, faster and exactly Hermitian. numpy
    # loops over the lines in one thread; split them over the cores.
    n_f = m.shape[0]
    w = np.empty(m.shape[:2])
    v = np.empty(m.shape, dtype=np.result_type(m.dtype, np.complex64))

    def part(lo: int, hi: int) -> None:
        with single_thread_blas():
            herm = 0.5 * (m[lo:hi] + np.conj(np.swapaxes(m[lo:hi], 1, 2)))
            ww, vv = np.linalg.eigh(herm)
            w[lo:hi] = np.clip(ww[:, ::-1], 0.0, None)
            v[lo:hi] = vv[:, :, ::-1]

    n_threads = min(os.cpu_count() or 1, max(1, n_f // 64))
    edges = np.linspace(0, n_f, n_threads + 1).astype(int)
    if n_threads > 1:
        with ThreadPoolExecutor(n_threads) as pool:
            [f.result() for f in [pool.submit(part, int(edges[i]), int(edges[i + 1])) for i in range(n_threads)]]
    else:
        part(0, n_f)
    return SingularSpectra(
        frequencies_hz=np.asarray(meta["frequencies_hz"], dtype=float),
        values=w,
        vectors=v,
        sample_rate_hz=float(meta["sample_rate_hz"]),
        segment_length=int(meta["segment_length"]),
        window=str(meta.get("window", "hann")),
        n_segments=int(meta.get("n_segments", 0)),
    )


def _neighbour_mac(vectors: np.ndarray, line: int, k: int, reach: int = 1) -> float:
    n_f = vectors.shape[0]
    u = vectors[line, :, k]
    vals = []
    for j in range(1, reach + 1):
        for ln in (line - j, line + j):
            if 0 <= ln < n_f:
                vals.append(float(vector_mac(u, vectors[ln, :, k])))
    return min(vals) if vals else float("nan")


def _default_band(spectra: SingularSpectra) -> tuple[float, float]:
    df = spectra.resolution_hz
    return (3 * df, 0.8 * spectra.sample_rate_hz / 2)


def sdof_bell(
    spectra: SingularSpectra,
    line: int,
    vector: np.ndarray,
    *,
    mac_threshold: float = 0.8,
    bandwidth: float = 0.1,
    first_index: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Contiguous lines around ``line`` whose singular vector matches ``vector``.

    At each line the first or second singular vector, whichever has the
    larger MAC with ``vector``, is taken; the walk away from ``line`` stops at
    the first line where that MAC is below ``mac_threshold`` or outside
    ``+-bandwidth`` (relative) of the frequency of ``line``.

    Returns
    -------
    lines : ndarray of int, sorted
    which : ndarray of int
        Singular index (0 or 1) used at each line.
    """
    f = spectra.frequencies_hz
    vecs = spectra.vectors
    n_f, n_ch = spectra.values.shape
    k_max = min(2, n_ch)
    f0 = f[line]
    lo, hi = f0 * (1 - bandwidth), f0 * (1 + bandwidth)
    lines = [line]
    which = [first_index]
    for direction in (-1, 1):
        i = line + direction
        while 0 <= i < n_f and lo <= f[i] <= hi:
            macs = vector_mac(vector[None, :], vecs[i, :, :k_max].T)
            k = int(np.argmax(macs))
            if macs[k] < mac_threshold:
                break
            lines.append(i)
            which.append(k)
            i += direction
    order = np.argsort(lines)
    return np.asarray(lines)[order], np.asarray(which)[order]


def pick_peaks(
    spectra: SingularSpectra,
    *,
    band: tuple[float, float] | None = None,
    prominence_db: float | None = None,
    mac_threshold: float = 0.8,
    bandwidth: float = 0.2,
    min_second_ratio: float | None = None,
    distinct_mac: float = 0.8,
    max_peaks: int | None = None,
) -> list[Peak]:
    """Automatic peak picking on the first two singular spectra.

    Candidates are the local maxima of the first and second singular values.
    Each candidate is followed along its *modal branch*: the lines around it
    whose first or second singular vector (the better match) keeps a MAC of
    at least ``mac_threshold`` with the candidate's vector (a resonance keeps
    one shape over its bell, a noise bump does not, and when two closely
    spaced modes cross, the branch follows each mode from one singular value
    to the other). A candidate is a peak when it is the maximum of its
    branch, the branch extends on both sides, and the branch prominence
    (peak minus the higher of the two branch minima, in dB) is at least
    ``prominence_db``. Candidates on the second singular value must exceed
    ``min_second_ratio`` times the first (the statistical floor of a rank-one
    estimate). A candidate whose shape matches an already accepted peak
    (MAC >= ``distinct_mac``) inside that peak's branch is the same mode.

    Parameters
    ----------
    spectra : SingularSpectra
    band : (float, float), optional
        Search band (Hz); default from 3 lines to 0.8 Nyquist.
    prominence_db : float, optional
        Default ``max(3, 5 * 4.34 / sqrt(n_segments))`` dB (5 standard
        deviations of a Welch estimate in dB).
    mac_threshold : float
        Shape-continuity threshold of a branch.
    bandwidth : float
        Relative half-width of a branch (0.2 = +-20 %).
    min_second_ratio : float, optional
        Default ``max(0.05, 4 n_channels / n_segments)``.
    distinct_mac : float
        Shapes with MAC below this are distinct modes.
    max_peaks : int, optional
        Keep the most prominent ones only.

    Returns
    -------
    list of Peak
        Sorted by frequency.
    """
    f = spectra.frequencies_hz
    vals = spectra.values
    n_f, n_ch = vals.shape
    if n_f < 3:
        raise ValueError(f"peak picking needs at least 3 frequency lines, got {n_f}")
    k_seg = max(spectra.n_segments, 1)
    if prominence_db is None:
        prominence_db = max(3.0, 5 * 4.34 / np.sqrt(k_seg))
    if min_second_ratio is None:
        min_second_ratio = max(0.05, 4.0 * n_ch / k_seg)
    lo, hi = band if band is not None else _default_band(spectra)
    inband = (f >= lo) & (f <= hi)
    top = np.max(vals[:, 0])
    if not top > 0:
        return []
    db = 10 * np.log10(np.maximum(vals, top * 1e-30))
    cands = []
    for k in range(min(2, n_ch)):
        idx, _ = find_peaks(db[:, k], prominence=0.3)
        for i in idx:
            if not inband[i]:
                continue
            if k == 1 and vals[i, 1] < min_second_ratio * vals[i, 0]:
                continue
            cands.append((db[i, k], int(i), k))
    cands.sort(reverse=True)
    peaks: list[Peak] = []
    branches: list[np.ndarray] = []
    for value_db, i, k in cands:
        u = spectra.vectors[i, :, k]
        lines, which = sdof_bell(spectra, i, u, mac_threshold=mac_threshold, bandwidth=bandwidth, first_index=k)
        if lines[0] == i or lines[-1] == i:
            continue  # shape not stable on both sides
        bv = db[lines, which]
        pos = int(np.nonzero(lines == i)[0][0])
        if np.max(bv) > value_db + 1e-9:
            continue  # a shoulder of a larger peak of the same shape
        # The base on each side includes the first line past the branch, where
        # another shape takes over (a line split over two bins has a short branch).
        left = np.min(bv[:pos])
        if lines[0] > 0:
            left = min(left, db[lines[0] - 1, 0])
        right = np.min(bv[pos + 1 :])
        if lines[-1] < n_f - 1:
            right = min(right, db[lines[-1] + 1, 0])
        prom = value_db - max(left, right)
        if prom < prominence_db:
            continue
        same = False
        for p, br in zip(peaks, branches):
            if (br[0] <= i <= br[-1] or lines[0] <= p.line <= lines[-1]) and vector_mac(u, p.vector) >= distinct_mac:
                same = True
                break
        if same:
            continue
        nm = _neighbour_mac(spectra.vectors, i, k)
        peaks.append(Peak(float(f[i]), i, k, float(vals[i, k]), float(prom), nm, u.copy()))
        branches.append(lines)
    if max_peaks is not None and len(peaks) > max_peaks:
        peaks = sorted(peaks, key=lambda p: -p.prominence_db)[:max_peaks]
    return sorted(peaks, key=lambda p: p.frequency_hz)


def manual_peaks(spectra: SingularSpectra, frequencies_hz: Sequence[float], *, search_fraction: float = 0.01) -> list[Peak]:
    """Peaks at user-given frequencies (the local maximum within +-``search_fraction``).

    When two requested frequencies fall within two lines of each other on the
    first singular value, the weaker one is taken on the second singular value
    (a closely spaced pair).

    Parameters
    ----------
    spectra : SingularSpectra
    frequencies_hz : sequence of float
        Requested frequencies (Hz), inside the spectra's range.
    search_fraction : float
        Relative half-width of the search window (at least one line).

    Returns
    -------
    list of Peak, sorted by frequency.
    """
    f = spectra.frequencies_hz
    df = spectra.resolution_hz
    out: list[Peak] = []
    for fr in frequencies_hz:
        fr = float(fr)
        if not (f[0] <= fr <= f[-1]):
            raise ValueError(f"manual frequency {fr} Hz outside the analysed range [{f[0]:.4g}, {f[-1]:.4g}] Hz")
        half = max(search_fraction * fr, df)
        win = np.nonzero(np.abs(f - fr) <= half)[0]
        k = 0
        i = int(win[np.argmax(spectra.values[win, 0])])
        if any(abs(p.line - i) < 2 and p.singular_index == 0 for p in out) and spectra.values.shape[1] > 1:
            k = 1
            i = int(win[np.argmax(spectra.values[win, 1])])
        out.append(
            Peak(float(f[i]), i, k, float(spectra.values[i, k]), float("nan"),
                 _neighbour_mac(spectra.vectors, i, k), spectra.vectors[i, :, k].copy(), True)
        )
    return sorted(out, key=lambda p: p.frequency_hz)
