"""Covariance-driven stochastic subspace identification (SSI-cov) with a stabilisation diagram.

Why next to EFDD: the paper's roller-battery modes are heavily damped (2-5 %)
and four of them lie within 13-16 Hz. EFDD estimates each mode's damping from
a handful of extrema of one SDOF bell's correlation (five to nine between 0.85
and 0.3 of the envelope at 5 %), and the bell of a mode in a cluster still
carries some of its neighbours; on 20-minute records with Table 3 damping
its damping scatters by 10-20 % (sd over seeds), and further when transits
leave only a third of the record. SSI-cov fits one linear state-space model
to the output correlations of all channels at once, so overlapping modes with
non-orthogonal shapes are separated by the model, not by a bell; on the same
records its damping scatters by 3-5 %.

Procedure (Peeters & De Roeck 1999, "Reference-based stochastic subspace
identification for output-only modal analysis"):

1. output correlation matrices ``R_k = E[y(t + k dt) y_ref(t)^T]`` for
   ``k = 0 .. 2 i`` (:func:`correlation_matrices`), streamed over the record
   after an optional decimation, from the sample pairs whose two samples are
   both valid (transits and gaps are left out pair by pair, so no Welch
   segment has to fit between two transits);
2. the block Toeplitz matrix ``T = [R_{i+a-b}]`` of ``i`` block rows and its
   SVD; for each model order ``n`` the observability matrix
   ``O = U_n S_n^(1/2)``, ``C`` its first block row and ``A`` from its shift
   structure;
3. poles ``lambda = ln(mu) / dt`` from the eigenvalues ``mu`` of ``A``:
   natural frequency ``|lambda| / 2 pi``, damping ``-Re(lambda) / |lambda|``,
   shape ``C psi``;
4. stabilisation: a pole is stable when the previous order has one within
   1 % in frequency, 5 % in damping (or 0.05 % absolute) and MAC >= 0.98
   (:func:`ssi_cov`);
5. a peak picked by FDD takes the stable poles that match it in frequency
   and shape, one pole per order, assigned jointly with the other peaks so
   that two close peaks never take the same pole (:func:`match_poles`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence, cast

import numpy as np
from scipy.optimize import linear_sum_assignment

from oma.spectral import _array_like, _as_chunks, _bad_samples, _Decimator

__all__ = [
    "CorrelationMatrices",
    "SsiPoles",
    "SsiEstimate",
    "correlation_matrices",
    "ssi_cov",
    "match_poles",
    "pole_clusters",
]


@dataclass(frozen=True)
class CorrelationMatrices:
    """Output correlation matrices of a multi-channel record.

    Attributes
    ----------
    values : ndarray, shape (n_lags, n_channels, n_refs)
        ``values[k, a, b] = E[y_a(t + k dt) y_ref_b(t)]`` (unit^2), means removed.
    sample_rate_hz : float
        Rate of the lags (Hz), after decimation; ``dt = 1 / sample_rate_hz``.
    n_pairs : ndarray of int, shape (n_lags,)
        Sample pairs averaged at each lag.
    references : tuple of int
        Channels used as references (columns).
    used_fraction : float
        Fraction of the (decimated) samples that were valid and not excluded.
    block_values : ndarray, shape (n_blocks, n_lags, n_channels, n_refs), or None
        The same from consecutive blocks of the record (for uncertainties).
    block_pairs : ndarray of int, shape (n_blocks, n_lags), or None
        Sample pairs of each block.
    decimate : int
        Decimation factor applied to the input.
    """

    values: np.ndarray
    sample_rate_hz: float
    n_pairs: np.ndarray
    references: tuple[int, ...]
    used_fraction: float
    block_values: np.ndarray | None = None
    decimate: int = 1
    block_pairs: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.values.ndim != 3:
            raise ValueError(f"values must be (n_lags, n_channels, n_refs), got {self.values.shape}")
        if self.n_pairs.shape != (self.values.shape[0],):
            raise ValueError("one pair count per lag is required")

    @property
    def lags_s(self) -> np.ndarray:
        """Lags (s), shape (n_lags,)."""
        return np.arange(self.values.shape[0]) / self.sample_rate_hz

    def leave_one_out(self, block: int) -> np.ndarray:
        """Correlations of the record without one block (for jackknife uncertainties), like ``values``."""
        if self.block_values is None or self.block_pairs is None:
            raise ValueError("no blocks: compute the correlations with n_blocks > 0")
        nb = self.block_pairs[block].astype(float)
        rest = np.maximum(self.n_pairs - nb, 1.0)
        return ((self.values * self.n_pairs[:, None, None] - self.block_values[block] * nb[:, None, None])
                / rest[:, None, None])


class _Accumulator:
    """Lagged sums of one block: products, lead and lag sums, pair counts (for exact centring)."""

    def __init__(self, n_lags: int, n_ch: int, refs: np.ndarray) -> None:
        r = refs.size
        self.prod = np.zeros((n_lags, n_ch, r))
        self.lead = np.zeros((n_lags, n_ch))
        self.lag = np.zeros((n_lags, r))
        self.count = np.zeros(n_lags)
        self.sum = np.zeros(n_ch)
        self.n_valid = 0.0

    def centred(self, mean: np.ndarray, refs: np.ndarray) -> np.ndarray:
        return _centred(self.prod, self.lead, self.lag, self.count, mean, refs)


def _centred(prod: np.ndarray, lead: np.ndarray, lag: np.ndarray, count: np.ndarray, mean: np.ndarray,
             refs: np.ndarray) -> np.ndarray:
    """Correlations about ``mean`` from the raw lagged sums: sum (y(t+k) - mu)(y_ref(t) - nu)^T / pairs."""
    mu, nu = mean, mean[refs]
    r = (prod - lead[:, :, None] * nu[None, None, :] - mu[None, :, None] * lag[:, None, :]
         + count[:, None, None] * mu[None, :, None] * nu[None, None, :])
    return r / np.maximum(count, 1.0)[:, None, None]


def correlation_matrices(
    data: np.ndarray,
    sample_rate_hz: float,
    *,
    max_lag: int,
    valid: np.ndarray | None = None,
    exclude: Sequence[tuple[int, int]] | None = None,
    decimate: int = 1,
    references: Sequence[int] | np.ndarray | None = None,
    n_blocks: int = 0,
    chunk: int = 1 << 18,
) -> CorrelationMatrices:
    """Output correlation matrices from sample pairs that are both valid, streamed.

    Parameters
    ----------
    data : ndarray, shape (n_channels, n_samples)
        Accelerations (m/s^2), time last; NaN marks a missing sample. May be a
        ``numpy.memmap``: it is read ``chunk`` samples at a time.
    sample_rate_hz : float
        Input sample rate (Hz).
    max_lag : int
        Largest lag, in samples at the decimated rate.
    valid : ndarray of bool, shape (n_channels, n_samples) or (n_samples,), optional
        False marks a missing sample.
    exclude : sequence of (int, int), optional
        Input-sample intervals ``[start, stop)`` to leave out (e.g. transits).
    decimate : int
        Anti-alias filter (:func:`oma.spectral.anti_alias_sos`, elliptic, 120 dB) and keep
        every ``decimate``-th sample; the filter's settling time after a
        missing sample is marked invalid too.
    references : sequence of int, optional
        Reference channels (columns of ``R_k``); default all.
    n_blocks : int
        Also return the correlations of this many consecutive blocks.
    chunk : int
        Input samples read at a time (memory is ``O(chunk * n_channels)``:
        64 MB of float64 for 30 channels with the default).

    Returns
    -------
    CorrelationMatrices
        Means (of the valid samples) removed exactly, after accumulation.

    Raises
    ------
    ValueError
        Bad shapes or parameters, or fewer valid pairs than ``10 * max_lag`` at some lag.
    """
    arr = _array_like(data)
    if arr.ndim != 2 or arr.shape[0] < 1:
        raise ValueError(f"data must be (n_channels, n_samples), got shape {arr.shape}")
    n_ch, n = arr.shape
    fs = float(sample_rate_hz)
    if not (np.isfinite(fs) and fs > 0):
        raise ValueError(f"sample_rate_hz must be > 0, got {sample_rate_hz}")
    q = int(decimate)
    if q < 1:
        raise ValueError(f"decimate must be >= 1, got {decimate}")
    K = int(max_lag)
    if K < 1:
        raise ValueError(f"max_lag must be >= 1, got {max_lag}")
    refs = np.arange(n_ch) if references is None else np.asarray(references, dtype=int)
    if refs.ndim != 1 or refs.size == 0 or refs.min() < 0 or refs.max() >= n_ch:
        raise ValueError(f"references must be channel indices in 0..{n_ch - 1}, got {references}")
    n_out = -(-n // q)
    nb = int(n_blocks) if n_blocks else 0
    block_len = -(-n_out // nb) if nb else n_out + 1
    accs = [_Accumulator(K + 1, n_ch, refs) for _ in range(max(nb, 1))]
    excl_out = sorted((max(0, a // q), min(n_out, -(-b // q))) for a, b in (exclude or []) if b > a)

    chunks, _ = _as_chunks(arr, valid, max(int(chunk), q))
    dec = _Decimator(q, n_ch) if q > 1 else None
    offset: np.ndarray | None = None
    tail_y = np.zeros((n_ch, 0))
    tail_m = np.zeros(0)
    pos = 0  # decimated index of the next new sample
    for x, v in chunks:
        bad = _bad_samples(x, v)
        if dec is not None:
            y, bad = dec(x, bad)
        else:
            y = np.asarray(x, dtype=np.float64)
        if offset is None:
            # a reference level (e.g. gravity) off the data keeps the sums well conditioned
            first = [row[np.isfinite(row)] for row in y]
            offset = np.array([r[0] if r.size else 0.0 for r in first])
        m = (~bad).astype(np.float64)
        for a, b in excl_out:
            lo, hi = max(a, pos) - pos, min(b, pos + y.shape[1]) - pos
            if hi > lo:
                m[lo:hi] = 0.0
        y = np.where(m[None, :] > 0, y - offset[:, None], 0.0)
        # feed in pieces that do not cross a block boundary (the block of a pair is its lead sample's)
        start = 0
        while start < y.shape[1]:
            blk = min((pos + start) // block_len, len(accs) - 1)
            stop = min(y.shape[1], (blk + 1) * block_len - pos) if nb else y.shape[1]
            stop = max(stop, start + 1)
            tail_y, tail_m = _feed(accs[blk], tail_y, tail_m, y[:, start:stop], m[start:stop], refs, K)
            start = stop
        pos += y.shape[1]
    total = sum(a.n_valid for a in accs)
    if total == 0:
        raise ValueError("no valid sample: everything missing or excluded")
    # sums of arrays (the 0 start of sum() is added to the first, exactly)
    mean = cast(np.ndarray, sum(a.sum for a in accs)) / total
    count = cast(np.ndarray, sum(a.count for a in accs))
    if np.min(count) < 10 * K:
        raise ValueError(f"too few valid sample pairs ({int(np.min(count))}) for lags up to {K}: record too short "
                         f"or too much excluded")
    values = _centred(cast(np.ndarray, sum(a.prod for a in accs)), cast(np.ndarray, sum(a.lead for a in accs)),
                      cast(np.ndarray, sum(a.lag for a in accs)), count, mean, refs)
    blocks = block_pairs = None
    if nb:
        blocks = np.stack([a.centred(mean, refs) for a in accs])
        block_pairs = np.stack([a.count for a in accs]).astype(np.int64)
    return CorrelationMatrices(values, fs / q, count.astype(np.int64), tuple(int(r) for r in refs),
                               float(total / max(pos, 1)), blocks, q, block_pairs)


def _feed(acc: _Accumulator, tail_y: np.ndarray, tail_m: np.ndarray, y: np.ndarray, m: np.ndarray,
          refs: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Add the pairs whose lead sample is in ``y`` (the lag sample may be in the tail)."""
    L = tail_m.size
    ey = np.concatenate([tail_y, y], axis=1)
    em = np.concatenate([tail_m, m])
    size = y.shape[1]
    er = ey[refs]
    for k in range(K + 1):
        s0 = max(L, k)
        if s0 >= L + size:
            continue
        lead_y, lead_m = ey[:, s0:], em[s0:]
        lag_y, lag_m = er[:, s0 - k : L + size - k], em[s0 - k : L + size - k]
        acc.prod[k] += lead_y @ lag_y.T
        acc.lead[k] += lead_y @ lag_m
        acc.lag[k] += lag_y @ lead_m
        acc.count[k] += lead_m @ lag_m
    acc.sum += y.sum(axis=1)
    acc.n_valid += float(m.sum())
    keep = min(K, ey.shape[1])
    return ey[:, ey.shape[1] - keep :].copy(), em[em.size - keep :].copy()


@dataclass(frozen=True)
class SsiPoles:
    """Every physical pole of every model order (the stabilisation diagram).

    Attributes
    ----------
    order : ndarray of int, shape (n_poles,)
        Model order the pole comes from.
    frequency_hz : ndarray, shape (n_poles,)
        Natural (undamped) frequency ``|lambda| / 2 pi`` (Hz).
    damping_ratio : ndarray, shape (n_poles,)
        ``-Re(lambda) / |lambda|`` (fraction).
    shapes : ndarray, shape (n_poles, n_channels), complex
        ``C psi``, unit norm.
    stable : ndarray of bool, shape (n_poles,)
        Matched at the previous order within the stability tolerances.
    orders : ndarray of int
        The model orders computed.
    singular_values : ndarray
        Singular values of the block Toeplitz matrix (to choose the orders).
    sample_rate_hz : float
        Rate of the correlations (Hz).
    block_rows : int
    """

    order: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    shapes: np.ndarray
    stable: np.ndarray
    orders: np.ndarray
    singular_values: np.ndarray
    sample_rate_hz: float
    block_rows: int

    @property
    def damped_frequency_hz(self) -> np.ndarray:
        """Damped frequency ``f sqrt(1 - zeta^2)`` (Hz), shape (n_poles,)."""
        return self.frequency_hz * np.sqrt(np.clip(1 - self.damping_ratio**2, 0.0, None))


def _toeplitz(R: np.ndarray, i: int) -> np.ndarray:
    """Block Toeplitz ``T[a, b] = R[i + a - b]`` of i block rows (R of at least 2 i lags after 0)."""
    l, r = R.shape[1], R.shape[2]
    T = np.empty((i * l, i * r))
    for a in range(i):
        for b in range(i):
            T[a * l : (a + 1) * l, b * r : (b + 1) * r] = R[i + a - b]
    return T


#: poles above this fraction of the Nyquist frequency are dropped: the anti-alias filter passes 0.8 of it
NYQUIST_FRACTION = 0.9


def ssi_cov(
    corr: CorrelationMatrices | np.ndarray,
    *,
    block_rows: int,
    orders: Sequence[int] | None = None,
    sample_rate_hz: float | None = None,
    max_damping: float = 0.25,
    tol_frequency: float = 0.01,
    tol_damping: float = 0.05,
    tol_mac: float = 0.98,
    damping_floor: float = 5e-4,
) -> SsiPoles:
    """Poles of every model order by covariance-driven SSI, with stability flags.

    Parameters
    ----------
    corr : CorrelationMatrices or ndarray, shape (n_lags, n_channels, n_refs)
        Output correlations; at least ``2 * block_rows + 1`` lags (lag 0 first).
    block_rows : int
        ``i``: the block Toeplitz matrix uses lags 1 .. 2 i - 1 and the model
        order is at most ``i * n_refs``. Its lag span ``i dt`` should cover at
        least one period of the lowest mode of interest.
    orders : sequence of int, optional
        Model orders (state dimension); default every even order from 2 to
        ``min(i * n_refs, 80)``.
    sample_rate_hz : float, optional
        Required when ``corr`` is a plain array.
    max_damping : float
        Poles more damped than this are dropped (noise modes).
    tol_frequency, tol_damping, tol_mac : float
        Stability: relative frequency and damping change and MAC to the
        nearest pole of the previous order.
    damping_floor : float
        A damping change below this (absolute, fraction) is stable too, so
        that the column of a sinusoid (damping ~0, jittering) is recognised
        as one and can be flagged as forcing.

    Returns
    -------
    SsiPoles
    """
    if isinstance(corr, CorrelationMatrices):
        R, fs = corr.values, corr.sample_rate_hz
    else:
        R = np.asarray(corr, dtype=float)
        if sample_rate_hz is None:
            raise ValueError("sample_rate_hz is required with a plain correlation array")
        fs = float(sample_rate_hz)
    if R.ndim != 3:
        raise ValueError(f"correlations must be (n_lags, n_channels, n_refs), got {R.shape}")
    i = int(block_rows)
    if i < 1 or R.shape[0] < 2 * i:
        raise ValueError(f"{R.shape[0]} lags cannot make {i} block rows (needs >= {2 * i})")
    l, r = R.shape[1], R.shape[2]
    n_max = i * r
    ords = np.arange(2, min(n_max, 80) + 1, 2) if orders is None else np.asarray(sorted(set(int(o) for o in orders)))
    if ords.size == 0 or ords[0] < 1 or ords[-1] > min(n_max, i * l):
        raise ValueError(f"model orders must be in 1..{min(n_max, i * l)}, got {list(ords)}")
    T = _toeplitz(R, i)
    U, s, _ = np.linalg.svd(T, full_matrices=False)
    dt = 1.0 / fs
    rows: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
    # With O = U_n D_n (D_n = diag(sqrt(s_n))), the shift-invariance least squares A = O_up^+ O_down is similar
    # to B = (U_up^T U_up)^-1 U_up^T U_down restricted to the first n columns: same eigenvalues, eigenvectors
    # D_n^-1 psi_B, and C psi_A = U[:l, :n] psi_B. The Gram matrices are formed once for the largest order,
    # instead of a least-squares solve on the (i l - l) x n matrix at every order (70 % of the SSI time).
    N = int(ords[-1])
    U_up, U_dn = U[:-l, :N], U[l:, :N]
    G, H = U_up.T @ U_up, U_up.T @ U_dn
    for n in ords:
        try:
            B = np.linalg.solve(G[:n, :n], H[:n, :n])
        except np.linalg.LinAlgError:
            B = np.linalg.lstsq(U_up[:, :n], U_dn[:, :n], rcond=None)[0]
        mu, psi = np.linalg.eig(B)
        C = U[:l, :n]
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = np.log(mu.astype(complex)) / dt
        absl = np.abs(lam)
        # a negative real eigenvalue is a "pole" at exactly the Nyquist frequency (seen: 1000/42 Hz with a
        # std of 7e-15 Hz after decimating by 21); nothing above the anti-alias pass band is a mode
        keep = np.isfinite(lam) & (lam.imag > 0) & (absl > 0) & (np.abs(np.angle(mu)) < NYQUIST_FRACTION * np.pi)
        lam, psi = lam[keep], psi[:, keep]
        f = np.abs(lam) / (2 * np.pi)
        z = -lam.real / np.abs(lam)
        ok = (z > 0) & (z < max_damping)
        phi = C @ psi[:, ok]
        nrm = np.linalg.norm(phi, axis=0)
        nrm[nrm == 0] = 1.0
        rows.append((int(n), f[ok], z[ok], (phi / nrm).T))
    order = np.concatenate([np.full(fr.size, n) for n, fr, _, _ in rows]).astype(int)
    freq = np.concatenate([fr for _, fr, _, _ in rows])
    damp = np.concatenate([zz for _, _, zz, _ in rows])
    shapes = np.concatenate([ph for _, _, _, ph in rows], axis=0) if freq.size else np.zeros((0, l), complex)
    stable = np.zeros(freq.size, dtype=bool)
    start = 0
    prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    for _n, fr, zz, ph in rows:
        if prev is not None and fr.size and prev[0].size:
            pf, pz, pph = prev
            df = np.abs(fr[:, None] - pf[None, :]) / fr[:, None]
            j = np.argmin(df, axis=1)
            # relative damping change, with an absolute floor: a sinusoid's "damping" jitters around zero
            dz_ok = np.abs(zz - pz[j]) < np.maximum(tol_damping * zz, damping_floor)
            macs = np.abs(np.sum(np.conj(ph) * pph[j], axis=1)) ** 2
            stable[start : start + fr.size] = (df[np.arange(fr.size), j] < tol_frequency) & dz_ok & (macs > tol_mac)
        prev = (fr, zz, ph)
        start += fr.size
    return SsiPoles(order, freq, damp, shapes, stable, ords, s, fs, i)


@dataclass(frozen=True)
class SsiEstimate:
    """The stable poles of one mode across model orders.

    Attributes
    ----------
    frequency_hz : float
        Damped frequency (Hz), median over the matched orders.
    natural_frequency_hz : float
        Undamped natural frequency (Hz), median.
    damping_ratio : float
        Median damping ratio (fraction).
    shape : ndarray, shape (n_channels,), complex
        Mean of the matched poles' shapes (rotated onto each other), unit norm.
    frequency_spread_hz, damping_spread : float
        Standard deviation over the matched orders (Hz, fraction): how much the
        estimate depends on the model order, not a statistical uncertainty.
    n_orders : int
        Model orders with a matched stable pole.
    orders : ndarray of int
    poles : ndarray of int
        Indices of the poles used (into the :class:`SsiPoles` arrays).
    """

    frequency_hz: float
    natural_frequency_hz: float
    damping_ratio: float
    shape: np.ndarray
    frequency_spread_hz: float
    damping_spread: float
    n_orders: int
    orders: np.ndarray
    poles: np.ndarray


def _estimate(poles: SsiPoles, idx: Sequence[int]) -> SsiEstimate:
    idx_arr = np.asarray(idx, dtype=int)
    z = poles.damping_ratio[idx_arr]
    fdd = poles.damped_frequency_hz[idx_arr]
    ph = poles.shapes[idx_arr]
    ref = ph[int(np.argsort(z)[z.size // 2])]
    rot = ph * np.exp(-1j * np.angle(np.sum(np.conj(ref)[None, :] * ph, axis=1)))[:, None]
    shape = rot.mean(axis=0)
    shape = shape / np.linalg.norm(shape)
    return SsiEstimate(float(np.median(fdd)), float(np.median(poles.frequency_hz[idx_arr])), float(np.median(z)),
                       shape, float(np.std(fdd)), float(np.std(z)), int(np.unique(poles.order[idx_arr]).size),
                       poles.order[idx_arr], idx_arr)


def match_poles(
    poles: SsiPoles,
    frequencies_hz: Sequence[float],
    vectors: np.ndarray,
    *,
    tolerance: float = 0.03,
    min_mac: float = 0.8,
    min_orders: int = 3,
    stable_only: bool = True,
) -> list[SsiEstimate | None]:
    """Estimates for given peaks from the poles that match them, one pole per peak and order.

    Parameters
    ----------
    poles : SsiPoles
    frequencies_hz : sequence of float
        Peak (damped) frequencies (Hz), e.g. from FDD.
    vectors : ndarray, shape (n_peaks, n_channels), complex
        Peak shapes (e.g. the singular vectors).
    tolerance : float
        Largest relative frequency distance of a matched pole.
    min_mac : float
        Smallest MAC between a matched pole's shape and the peak's.
    min_orders : int
        A peak matched at fewer orders gets None.
    stable_only : bool
        Only stable poles are candidates.

    Returns
    -------
    list of SsiEstimate or None, one per peak.

    Notes
    -----
    At every order the peaks and the candidate poles are assigned jointly
    (``scipy.optimize.linear_sum_assignment`` on a cost adding the frequency
    distance in tolerances and ``1 - MAC``), so two close peaks never share a
    pole and a peak takes the pole whose shape is its own.
    """
    fr = np.asarray(frequencies_hz, dtype=float)
    v = np.atleast_2d(np.asarray(vectors))
    if v.shape[0] != fr.size:
        raise ValueError(f"{fr.size} frequencies but {v.shape[0]} vectors")
    if fr.size == 0:
        return []
    if v.shape[1] != poles.shapes.shape[1]:
        raise ValueError(f"vectors have {v.shape[1]} channels, the poles {poles.shapes.shape[1]}")
    vn = v / np.linalg.norm(v, axis=1)[:, None]
    fd = poles.damped_frequency_hz
    picks: list[list[int]] = [[] for _ in range(fr.size)]
    for n in poles.orders:
        cand = np.nonzero((poles.order == n) & (poles.stable if stable_only else True))[0]
        if cand.size == 0:
            continue
        dist = np.abs(fd[cand][None, :] - fr[:, None]) / fr[:, None]
        macs = np.abs(np.conj(vn) @ poles.shapes[cand].T) ** 2
        allowed = (dist <= tolerance) & (macs >= min_mac)
        if not allowed.any():
            continue
        cost = np.where(allowed, dist / tolerance + (1 - macs) / max(1 - min_mac, 1e-9), 1e6)
        ri, ci = linear_sum_assignment(cost)
        for a, b in zip(ri, ci):
            if allowed[a, b]:
                picks[a].append(int(cand[b]))
    return [_estimate(poles, idx) if len(idx) >= min_orders else None for idx in picks]


def pole_clusters(
    poles: SsiPoles,
    *,
    band: tuple[float, float] | None = None,
    exclude: Sequence[int] | np.ndarray | None = None,
    tol_frequency: float = 0.01,
    min_mac: float = 0.9,
    min_orders: int | None = None,
) -> list[SsiEstimate]:
    """Physical modes of a stabilisation diagram: columns of stable poles with one shape.

    Parameters
    ----------
    poles : SsiPoles
    band : (float, float), optional
        Damped-frequency band (Hz) searched.
    exclude : sequence of int, optional
        Pole indices already taken (e.g. by :func:`match_poles`).
    tol_frequency : float
        Relative frequency distance of a pole to its column's seed.
    min_mac : float
        Smallest MAC of a pole's shape with the seed's.
    min_orders : int, optional
        A column must hold stable poles at this many orders; default a
        quarter of the orders computed (at least 3).

    Returns
    -------
    list of SsiEstimate, by frequency.

    Notes
    -----
    Greedy: the stable pole with the most neighbours (within ``tol_frequency``
    and ``min_mac``) seeds a column, which takes at each order the neighbour
    nearest in frequency; its poles are removed and the next seed is chosen.
    """
    fd = poles.damped_frequency_hz
    cand = poles.stable.copy()
    if band is not None:
        cand &= (fd >= band[0]) & (fd <= band[1])
    if exclude is not None:
        ex = np.asarray(exclude, dtype=int)
        cand[ex[(ex >= 0) & (ex < cand.size)]] = False
    idx = np.nonzero(cand)[0]
    need = int(min_orders) if min_orders is not None else max(3, poles.orders.size // 4)
    if idx.size == 0:
        return []
    f = fd[idx]
    near = np.abs(f[:, None] - f[None, :]) <= tol_frequency * f[:, None]
    near &= np.abs(np.conj(poles.shapes[idx]) @ poles.shapes[idx].T) ** 2 >= min_mac
    alive = np.ones(idx.size, dtype=bool)
    out: list[SsiEstimate] = []
    while alive.any():
        counts = np.where(alive, (near & alive[None, :]).sum(axis=1), -1)
        seed = int(np.argmax(counts))
        members = np.nonzero(near[seed] & alive)[0]
        col: list[int] = []
        for n in np.unique(poles.order[idx[members]]):
            at = members[poles.order[idx[members]] == n]
            col.append(int(at[np.argmin(np.abs(f[at] - f[seed]))]))
        alive[members] = False
        alive[seed] = False
        if len(col) >= need:
            out.append(_estimate(poles, idx[np.asarray(col)]))
    return sorted(out, key=lambda e: e.frequency_hz)
