"""Modes, mode sets, the Modal Assurance Criterion and the pairing of two mode sets.

Identified modes (from :mod:`oma`) and predicted modes (from :mod:`model`) are
both :class:`ModeSet` objects, so that one function, :func:`compare_modes`,
pairs and compares them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Sequence, TypeVar

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

__all__ = [
    "Body",
    "Method",
    "Estimate",
    "BODY_ORDER",
    "Mode",
    "ModeSet",
    "ModePair",
    "mac",
    "mac_matrix",
    "comac",
    "modal_phase_collinearity",
    "normalise_shape",
    "compare_modes",
    "consensus_modes",
]


def normalise_shape(shape: np.ndarray) -> np.ndarray:
    """Return a real, unit-norm version of a (possibly complex) mode shape.

    The shape is rotated in the complex plane so that its largest component is
    real, then the real part is taken, scaled to unit Euclidean norm and signed
    so that the component of largest magnitude is positive.

    Parameters
    ----------
    shape : ndarray, shape (n_points,)
        Mode shape, real or complex (any unit).

    Returns
    -------
    ndarray, shape (n_points,), float
        Unit-norm real shape (nondimensional).
    """
    phi = np.asarray(shape)
    if phi.ndim != 1 or phi.size == 0:
        raise ValueError(f"a mode shape must be a non-empty 1-D array, got shape {phi.shape}")
    if np.iscomplexobj(phi):
        k = int(np.argmax(np.abs(phi)))
        if np.abs(phi[k]) > 0:
            phi = phi * np.exp(-1j * np.angle(phi[k]))
        phi = phi.real
    phi = np.asarray(phi, dtype=float)
    norm = np.linalg.norm(phi)
    if not np.isfinite(norm) or norm == 0:
        raise ValueError("a mode shape must have a finite, non-zero norm")
    phi = phi / norm
    k = int(np.argmax(np.abs(phi)))
    return phi if phi[k] >= 0 else -phi


def mac(phi_a: np.ndarray, phi_b: np.ndarray) -> float:
    """Modal Assurance Criterion between two shapes (0 = orthogonal, 1 = collinear).

    ``MAC = |phi_a^H phi_b|^2 / ((phi_a^H phi_a)(phi_b^H phi_b))``; complex
    shapes are allowed.

    Parameters
    ----------
    phi_a, phi_b : ndarray, shape (n_points,)
        Shapes sampled at the same points (any unit).
    """
    a = np.asarray(phi_a)
    b = np.asarray(phi_b)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"MAC needs two 1-D shapes of equal length, got {a.shape} and {b.shape}")
    den = np.real(np.vdot(a, a)) * np.real(np.vdot(b, b))
    if den == 0:
        raise ValueError("MAC of a zero shape is undefined")
    return float(np.abs(np.vdot(a, b)) ** 2 / den)


def mac_matrix(shapes_a: np.ndarray, shapes_b: np.ndarray) -> np.ndarray:
    """MAC between every shape of one set and every shape of another.

    Parameters
    ----------
    shapes_a : ndarray, shape (n_a, n_points)
    shapes_b : ndarray, shape (n_b, n_points)
        One shape per row, sampled at the same points.

    Returns
    -------
    ndarray, shape (n_a, n_b)
        MAC values in [0, 1].
    """
    a = np.atleast_2d(np.asarray(shapes_a))
    b = np.atleast_2d(np.asarray(shapes_b))
    if a.shape[1] != b.shape[1]:
        raise ValueError(
            f"shapes are sampled at different numbers of points: {a.shape[1]} and {b.shape[1]}"
        )
    cross = np.abs(a.conj() @ b.T) ** 2
    na = np.real(np.einsum("ij,ij->i", a.conj(), a))
    nb = np.real(np.einsum("ij,ij->i", b.conj(), b))
    den = np.outer(na, nb)
    if np.any(den == 0):
        raise ValueError("MAC of a zero shape is undefined")
    return cross / den


def comac(shapes_a: np.ndarray, shapes_b: np.ndarray) -> np.ndarray:
    """Coordinate Modal Assurance Criterion of each point over paired modes, signed (1 = the point moves as
    predicted in every pair, 0 = not at all, -1 = against it).

    Each pair is first scaled to unit norm and ``b`` turned onto ``a`` (the phase of ``a^H b``, the sign of
    the modal scale factor); with ``s_j = sum_k Re(conj(a_kj) b_kj)``,
    ``COMAC_j = sign(s_j) s_j^2 / (sum_k |a_kj|^2 sum_k |b_kj|^2)``. Lieven and Ewins' COMAC sums absolute
    products, which leaves a point at 1 whatever its polarity and hides part of a misplaced point's scatter;
    the signed sum goes to about 0 at a point measured at the wrong place (its products change sign from mode to
    mode) and to -1 at a point measured with reversed polarity (a logger mounted otherwise than the manifest
    says), and is the classical value (Allemang's, with signed products) elsewhere.

    Parameters
    ----------
    shapes_a, shapes_b : ndarray, shape (n_pairs, n_points)
        Row k of each: the shapes of the k-th pair (e.g. identified and model), at the same points.

    Returns
    -------
    ndarray, shape (n_points,)
        In [-1, 1]; NaN at a point where either set is zero in every pair. Pairs with a non-finite value or a
        zero shape are left out.
    """
    a = np.atleast_2d(np.asarray(shapes_a, dtype=complex))
    b = np.atleast_2d(np.asarray(shapes_b, dtype=complex))
    if a.shape != b.shape:
        raise ValueError(f"COMAC needs paired shapes of one shape, got {a.shape} and {b.shape}")
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    a, b = a[ok], b[ok]
    na, nb = np.linalg.norm(a, axis=1, keepdims=True), np.linalg.norm(b, axis=1, keepdims=True)
    keep = (na[:, 0] > 0) & (nb[:, 0] > 0)
    a, b = a[keep] / na[keep], b[keep] / nb[keep]
    msf = np.einsum("kj,kj->k", a.conj(), b)
    b = b * np.where(np.abs(msf) > 0, np.conj(msf) / np.maximum(np.abs(msf), 1e-300), 1.0)[:, None]
    sums = np.sum(np.real(a.conj() * b), axis=0)
    num = np.sign(sums) * sums**2
    den = np.sum(np.abs(a) ** 2, axis=0) * np.sum(np.abs(b) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def modal_phase_collinearity(shape: np.ndarray) -> float:
    """Modal phase collinearity (MPC) of a complex shape: 1 for a real (normal) mode.

    Uses the eigenvalue form of Pappa et al.: with ``Sxx = Re.Re``,
    ``Syy = Im.Im`` and ``Sxy = Re.Im``, MPC = ((l1 - l2)/(l1 + l2))^2, where
    l1, l2 are the eigenvalues of [[Sxx, Sxy], [Sxy, Syy]].

    Parameters
    ----------
    shape : ndarray, shape (n_points,)
        Complex or real shape.
    """
    phi = np.asarray(shape, dtype=complex)
    x, y = phi.real, phi.imag
    sxx, syy, sxy = float(x @ x), float(y @ y), float(x @ y)
    tr = sxx + syy
    if tr == 0:
        raise ValueError("MPC of a zero shape is undefined")
    disc = np.sqrt((sxx - syy) ** 2 + 4 * sxy**2)
    return float((disc / tr) ** 2)


E = TypeVar("E", bound=Enum)


class Body(str, Enum):
    """The structure a mode belongs to (the manifest's body kinds)."""

    BATTERY = "battery"
    TOWER = "tower"
    CABIN = "cabin"


def _enum(kind: type[E], text: str) -> E | None:
    """``kind(text)``, None for an empty text (a column left blank)."""
    return kind(text) if text else None


class Method(str, Enum):
    """How a mode was found or how its values were estimated."""

    SSI_COV = "ssi-cov"
    EFDD = "efdd"
    FDD_PEAK = "fdd-peak"
    LOG_DECREMENT = "log-decrement"
    EIGEN = "eigen"
    TRUTH = "truth"


#: order of the bodies in a mode set (and so of the mode numbers in every output)
BODY_ORDER: tuple[Body | None, ...] = (None, Body.BATTERY, Body.TOWER, Body.CABIN)


@dataclass(frozen=True)
class Estimate:
    """One estimator's values for a mode.

    Attributes
    ----------
    method : Method
    frequency_hz : float
        Damped natural frequency (Hz).
    damping_ratio : float
        Viscous damping ratio (fraction); NaN if the estimator gives none.
    frequency_std_hz, damping_std : float
        Standard deviations (Hz, fraction); NaN if unknown.
    """

    method: Method
    frequency_hz: float
    damping_ratio: float = float("nan")
    frequency_std_hz: float = float("nan")
    damping_std: float = float("nan")

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", Method(self.method))


@dataclass(frozen=True)
class Mode:
    """One mode, identified or predicted: the one record every output is written from.

    Attributes
    ----------
    frequency_hz : float
        Natural (damped, for identified modes) frequency in Hz.
    damping_ratio : float
        Viscous damping ratio as a fraction (0.02 = 2 %); NaN if unknown.
    shape : ndarray, shape (n_points,)
        Real, unit-norm shape at the points named by the owning :class:`ModeSet`
        (NaN at points the mode was not measured on).
    frequency_std_hz : float
        Standard deviation of ``frequency_hz`` (Hz); NaN if unknown.
    damping_std : float
        Standard deviation of ``damping_ratio`` (fraction); NaN if unknown.
    mpc : float
        Modal phase collinearity of the complex shape (1 = real mode); NaN if unknown.
    method : Method or None
        The estimator of the reported frequency, damping and shape.
    found_by : Method or None
        What detected the mode: an FDD peak (``FDD_PEAK``), a column of stable
        SSI poles no FDD peak took (``SSI_COV``), a free decay
        (``LOG_DECREMENT``), the model (``EIGEN``).
    body : Body or None
        The structure the mode belongs to (None: not said, e.g. plain arrays).
    estimates : tuple of Estimate
        Every estimator's values for this mode (e.g. EFDD beside SSI-cov), the
        reported one included.
    flags : tuple of str
        Cautions a reader must see beside the values (e.g. a probable merged
        pair, a forcing line within the mode's bandwidth).
    label : str
        Free text (e.g. the dominant DOF group of a model mode). Never used to
        decide anything.
    """

    frequency_hz: float
    damping_ratio: float = float("nan")
    shape: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frequency_std_hz: float = float("nan")
    damping_std: float = float("nan")
    mpc: float = float("nan")
    method: Method | None = None
    found_by: Method | None = None
    body: Body | None = None
    estimates: tuple[Estimate, ...] = ()
    flags: tuple[str, ...] = ()
    label: str = ""

    def __post_init__(self) -> None:
        if not np.isfinite(self.frequency_hz) or self.frequency_hz < 0:
            raise ValueError(f"mode frequency must be finite and >= 0 Hz, got {self.frequency_hz}")
        if np.isfinite(self.damping_ratio) and not (-1.0 < self.damping_ratio < 1.0):
            raise ValueError(
                f"damping ratio is a fraction in (-1, 1), got {self.damping_ratio} (percent given?)"
            )
        shape = np.asarray(self.shape, dtype=float)
        if shape.ndim != 1:
            raise ValueError(f"mode shape must be 1-D, got shape {shape.shape}")
        object.__setattr__(self, "shape", shape)
        for name, kind in (("method", Method), ("found_by", Method), ("body", Body)):
            value = getattr(self, name)
            if value is not None and value != "":
                object.__setattr__(self, name, kind(value))
            else:
                object.__setattr__(self, name, None)
        object.__setattr__(self, "estimates", tuple(self.estimates))
        object.__setattr__(self, "flags", tuple(self.flags))
        methods = [e.method for e in self.estimates]
        if len(set(methods)) != len(methods):
            raise ValueError(f"one estimate per method, got {[m.value for m in methods]}")

    def estimate(self, method: Method | str) -> Estimate | None:
        """This mode's estimate by ``method``, or None."""
        method = Method(method)
        return next((e for e in self.estimates if e.method is method), None)

    def with_estimate(self, estimate: Estimate) -> "Mode":
        """The same mode with ``estimate`` added (replacing one by the same method)."""
        rest = tuple(e for e in self.estimates if e.method is not estimate.method)
        return replace(self, estimates=rest + (estimate,))

    def reported_estimate(self) -> Estimate:
        """The reported values as an :class:`Estimate` (method: ``method``, or FDD_PEAK)."""
        return Estimate(self.method or Method.FDD_PEAK, self.frequency_hz, self.damping_ratio,
                        self.frequency_std_hz, self.damping_std)


def _sort_key(m: Mode) -> tuple[int, float]:
    return BODY_ORDER.index(m.body), m.frequency_hz


@dataclass(frozen=True)
class ModeSet:
    """An ordered set of modes whose shapes are sampled at the same named points.

    The order (by body: unspecified, battery, tower, cabin; then by
    frequency) is the mode numbering of every output: mode ``k`` is
    ``modes[k - 1]``.

    Attributes
    ----------
    modes : tuple of Mode
    points : tuple of str
        Name of each shape component (e.g. sensor ``"S01"`` or DOF ``"theta_A1"``).
    source : str
        Where the set comes from (``"identified"``, ``"model"``, ...).
    """

    modes: tuple[Mode, ...]
    points: tuple[str, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        modes = tuple(sorted(self.modes, key=_sort_key))
        object.__setattr__(self, "modes", modes)
        object.__setattr__(self, "points", tuple(self.points))
        for i, m in enumerate(modes):
            if m.shape.size and m.shape.size != len(self.points):
                raise ValueError(
                    f"mode {i + 1} has {m.shape.size} shape components but the set names "
                    f"{len(self.points)} points"
                )

    def __len__(self) -> int:
        return len(self.modes)

    def __iter__(self):
        return iter(self.modes)

    def __getitem__(self, i: int) -> Mode:
        return self.modes[i]

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Frequencies in Hz, shape (n_modes,)."""
        return np.array([m.frequency_hz for m in self.modes], dtype=float)

    @property
    def damping_ratios(self) -> np.ndarray:
        """Damping ratios (fraction), shape (n_modes,)."""
        return np.array([m.damping_ratio for m in self.modes], dtype=float)

    @property
    def shapes(self) -> np.ndarray:
        """Shapes, shape (n_modes, n_points)."""
        if not self.modes:
            return np.zeros((0, len(self.points)))
        return np.vstack([m.shape if m.shape.size else np.full(len(self.points), np.nan) for m in self.modes])

    def numbered(self) -> list[tuple[int, Mode]]:
        """``(number, mode)`` pairs, numbered from 1 in the set's order (the ``mode`` column of every output)."""
        return list(enumerate(self.modes, start=1))

    def of_body(self, body: Body | str | None) -> "ModeSet":
        """The modes of one body (same points)."""
        b = None if body is None else Body(body)
        return ModeSet(tuple(m for m in self.modes if m.body is b), self.points, self.source)

    def merged(self, other: "ModeSet") -> "ModeSet":
        """Both sets' modes in one set, shapes over the union of their points (NaN where not measured)."""
        points = tuple(dict.fromkeys(self.points + other.points))
        modes = []
        for ms in (self, other):
            idx = [points.index(p) for p in ms.points]
            for m in ms.modes:
                shape = np.zeros(0)
                if m.shape.size:
                    shape = np.full(len(points), np.nan)
                    shape[idx] = m.shape
                modes.append(replace(m, shape=shape))
        return ModeSet(tuple(modes), points, self.source or other.source)

    def subset(self, points: Sequence[str]) -> "ModeSet":
        """The same modes with shapes restricted (and reordered) to ``points``."""
        missing = [p for p in points if p not in self.points]
        if missing:
            raise KeyError(f"points not in this mode set: {missing}")
        idx = [self.points.index(p) for p in points]
        modes = []
        for m in self.modes:
            shape = m.shape[idx] if m.shape.size else m.shape
            nrm = np.linalg.norm(shape) if shape.size and np.all(np.isfinite(shape)) else 0.0
            modes.append(replace(m, shape=shape / nrm if nrm > 0 else shape))
        return ModeSet(tuple(modes), tuple(points), self.source)

    def to_dataframe(self) -> pd.DataFrame:
        """One row per mode (``mode`` numbered from 1); shapes as columns ``shape:<point>``."""
        rows = []
        for i, m in self.numbered():
            row = {
                "mode": i,
                "body": m.body.value if m.body else "",
                "frequency_hz": m.frequency_hz,
                "damping_ratio": m.damping_ratio,
                "frequency_std_hz": m.frequency_std_hz,
                "damping_std": m.damping_std,
                "mpc": m.mpc,
                "method": m.method.value if m.method else "",
                "found_by": m.found_by.value if m.found_by else "",
                "flags": "; ".join(m.flags),
                "label": m.label,
            }
            for p, v in zip(self.points, m.shape if m.shape.size else [np.nan] * len(self.points)):
                row[f"shape:{p}"] = v
            rows.append(row)
        return pd.DataFrame(rows)

    @classmethod
    def from_dataframe(cls, frame: pd.DataFrame, source: str = "") -> "ModeSet":
        """Inverse of :meth:`to_dataframe` (estimates other than the reported one are not carried)."""
        shape_cols = [c for c in frame.columns if str(c).startswith("shape:")]
        points = tuple(str(c)[len("shape:"):] for c in shape_cols)

        def text(row, key: str) -> str:
            v = row.get(key, "")
            return "" if v is None or (isinstance(v, float) and not np.isfinite(v)) else str(v)

        modes = []
        for _, row in frame.iterrows():
            modes.append(
                Mode(
                    frequency_hz=float(row["frequency_hz"]),
                    damping_ratio=float(row.get("damping_ratio", np.nan)),
                    shape=np.array([row[c] for c in shape_cols], dtype=float),
                    frequency_std_hz=float(row.get("frequency_std_hz", np.nan)),
                    damping_std=float(row.get("damping_std", np.nan)),
                    mpc=float(row.get("mpc", np.nan)),
                    method=_enum(Method, text(row, "method")),
                    found_by=_enum(Method, text(row, "found_by")),
                    body=_enum(Body, text(row, "body")),
                    flags=tuple(f.strip() for f in text(row, "flags").split(";") if f.strip()),
                    label=text(row, "label"),
                )
            )
        return cls(tuple(modes), points, source)


@dataclass(frozen=True)
class ModePair:
    """One identified mode paired with one predicted mode.

    Attributes
    ----------
    index_a, index_b : int
        0-based indices in the first and second set.
    frequency_a_hz, frequency_b_hz : float
        Frequencies (Hz).
    frequency_error_pct : float
        ``100 (f_b - f_a) / f_a``: error of the second (predicted) set relative to the first.
    mac : float
        MAC between the two shapes (NaN when shapes are missing).
    """

    index_a: int
    index_b: int
    frequency_a_hz: float
    frequency_b_hz: float
    frequency_error_pct: float
    mac: float


def compare_modes(
    first: ModeSet,
    second: ModeSet,
    *,
    mac_weight: float = 0.5,
    max_frequency_error: float = 0.3,
    min_mac: float = 0.0,
) -> list[ModePair]:
    """Pair the modes of two sets one to one (e.g. identified vs model).

    The pairing minimises, over all one-to-one assignments (Hungarian
    algorithm), the cost ``(1 - w) |ln(f_b/f_a)| / ln(1 + max_err) + w (1 - MAC)``
    where ``w = mac_weight``. Pairs whose relative frequency difference exceeds
    ``max_frequency_error`` or whose MAC is below ``min_mac`` are dropped.

    Parameters
    ----------
    first, second : ModeSet
        The two sets. Shapes are compared on the points the sets share (in the
        order of ``first``); with no shared points only frequencies are used.
    mac_weight : float
        Weight of the shape term in the cost, in [0, 1].
    max_frequency_error : float
        Largest relative frequency difference of a valid pair (0.3 = 30 %).
    min_mac : float
        Smallest MAC of a valid pair.

    Returns
    -------
    list of ModePair
        Sorted by the index in ``first``.
    """
    if not 0 <= mac_weight <= 1:
        raise ValueError(f"mac_weight must be in [0, 1], got {mac_weight}")
    if len(first) == 0 or len(second) == 0:
        return []
    common = [p for p in first.points if p in second.points]
    fa = first.frequencies_hz
    fb = second.frequencies_hz
    if np.any(fa <= 0) or np.any(fb <= 0):
        raise ValueError("mode pairing needs strictly positive frequencies")
    freq_cost = np.abs(np.log(fb[None, :] / fa[:, None])) / np.log1p(max_frequency_error)
    macs = np.full((len(fa), len(fb)), np.nan)
    if common:
        sa = np.nan_to_num(first.subset(common).shapes)
        sb = np.nan_to_num(second.subset(common).shapes)
        if np.all(np.linalg.norm(sa, axis=1) > 0) and np.all(np.linalg.norm(sb, axis=1) > 0):
            macs = mac_matrix(sa, sb)
    w = mac_weight if np.all(np.isfinite(macs)) else 0.0
    cost = (1 - w) * freq_cost + w * (1 - np.nan_to_num(macs, nan=0.0))
    rows, cols = linear_sum_assignment(cost)
    pairs = []
    for i, j in zip(rows, cols):
        rel = abs(fb[j] / fa[i] - 1)
        m = float(macs[i, j])
        if rel > max_frequency_error or (np.isfinite(m) and m < min_mac):
            continue
        pairs.append(
            ModePair(int(i), int(j), float(fa[i]), float(fb[j]), float(100 * (fb[j] - fa[i]) / fa[i]), m)
        )
    return sorted(pairs, key=lambda p: p.index_a)


def consensus_modes(sets: Sequence[ModeSet], *, tolerance: float = 0.02,
                    min_count: int | None = None) -> list[tuple[Mode, int]]:
    """Modes that several independent identifications agree on (e.g. one per logger).

    Modes of all sets are grouped when their frequencies lie within
    ``tolerance`` (relative) of the group's lowest; a group is kept when it
    holds modes of at least ``min_count`` different sets (default: a
    majority, ``len(sets) // 2 + 1``). The kept mode has the median
    frequency, damping and MPC of the group and the median of its standard
    deviations: the sets are taken to observe the same structure (the loggers
    ride the same cabin), so their scatter over sqrt(n) would understate the
    uncertainty of any one of them.

    Parameters
    ----------
    sets : sequence of ModeSet
        One identification each (frequencies in Hz).
    tolerance : float
        Relative frequency tolerance of a group.
    min_count : int, optional

    Returns
    -------
    list of (Mode, int)
        The consensus modes (no shape, ``method`` the most common, ``estimates``
        the median of each method's) with the number of sets that found them.
    """
    need = len(sets) // 2 + 1 if min_count is None else int(min_count)
    found = sorted(((k, m) for k, ms in enumerate(sets) for m in ms), key=lambda t: t[1].frequency_hz)
    out: list[tuple[Mode, int]] = []
    i = 0
    while i < len(found):
        j = i
        while j + 1 < len(found) and found[j + 1][1].frequency_hz <= found[i][1].frequency_hz * (1 + tolerance):
            j += 1
        group = found[i : j + 1]
        i = j + 1
        count = len({k for k, _ in group})
        if count < need:
            continue
        modes = [m for _, m in group]
        methods = [m.method for m in modes if m.method is not None]
        estimates = []
        for meth in Method:
            es = [e for m in modes if (e := m.estimate(meth)) is not None]
            if es:
                estimates.append(Estimate(meth, float(np.median([e.frequency_hz for e in es])),
                                          _median([e.damping_ratio for e in es]),
                                          _median([e.frequency_std_hz for e in es]),
                                          _median([e.damping_std for e in es])))
        mode = Mode(float(np.median([m.frequency_hz for m in modes])),
                    _median([m.damping_ratio for m in modes]),
                    frequency_std_hz=_median([m.frequency_std_hz for m in modes]),
                    damping_std=_median([m.damping_std for m in modes]),
                    mpc=_median([m.mpc for m in modes]),
                    method=max(sorted(set(methods)), key=methods.count) if methods else None,
                    found_by=modes[0].found_by, body=modes[0].body, estimates=tuple(estimates),
                    flags=tuple(dict.fromkeys(f for m in modes for f in m.flags)))
        out.append((mode, count))
    return out


def _median(values: Sequence[float]) -> float:
    """Median of the finite values; NaN when there are none."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else float("nan")
