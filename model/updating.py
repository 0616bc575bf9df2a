"""Model updating against identified modes: which parameters, by how much, with what gain.

:func:`update_parameters` pairs measured modes (an :class:`oma.modes.ModeSet`)
with the model's by MAC and frequency (:func:`oma.modes.compare_modes`, not by
order), fits multiplicative factors on physically argued parameters
(:data:`PARAMETERS`), and chooses *which* parameters to update by their
leave-one-mode-out prediction error, not by the fit:

* every candidate set (none, each single ``K_i``, all ``K_i`` together, ``N0``,
  ``N0`` + one ``K_i``, ...; :func:`default_candidates`) is fitted to all the
  paired modes, then once per mode with that mode left out; the left-out
  mode's frequency predicted by that fit gives the candidate's
  ``loo_rms_pct``;
* a candidate is eligible only if every factor differs from 1 by more
  than a Student-t / Bonferroni number of standard deviations (the larger
  of the Jacobian and jackknife estimates), so that noise on the modes of a
  nominal structure gets no update with a family-wise probability of 95 %;
* starting from "no change", the best eligible set of each size replaces
  the current choice only if its ``loo_rms_pct`` is ``selection_margin``
  (15 %) lower.

This is what tells a global change (``N0``: every frequency moves the same
way) from a local one (one roller's ``K_i`` moves some modes much more than
others): with the wrong kind of parameter, the modes left out are predicted
badly.

The fit
-------
Unknowns are ``x = ln(factor)``, one per parameter, bounded by the
parameter's factor bounds. Residuals are ``ln(f_model / f_measured)`` of the
paired modes (relative, so modes weigh alike whatever their frequency).
Levenberg-Marquardt steps with the bounds enforced in each step
(:func:`scipy.optimize.lsq_linear`); the modes are re-paired at every
iteration, and the finite-difference Jacobian follows each paired model mode
by its shape over all DOFs (so a crossing of two model modes does not
corrupt a derivative). Standard deviations: from the Jacobian and the
residual variance at the solution (``std``) and a delete-one-mode jackknife
over the leave-one-out fits (``std_jackknife``).

Nondimensional form and what is identifiable
--------------------------------------------
Times are in units of ``t_c = sqrt(rhoA_eq L_b^4 / EI_eq)``, so the beam's
``EI`` is 1 by construction. A change of the real ``EI_eq`` by ``a`` with
everything else fixed in SI is, in the model's units, the beam block of the
stiffness times ``a`` (:func:`apply_factors` expresses it in the units of
the updated beam: every stiffness / ``a``, ``t_c / sqrt(a)``). Scaling *all*
stiffnesses (``K_all``, ``N0``, ``EI_beam``) by one factor is a time-scale
error, which moves every frequency by the same ratio; it is therefore not a
separate parameter. Damping does not enter.

Speed: one model evaluation is an assembly of stored pieces of
:class:`model.system.RollerBatteryModel` (contact gradients, point
Jacobians, cable and beam matrices, all linear in the parameters updated
here) and one 28 x 28 generalised eigenproblem, 0.3-0.5 ms;
``tests/model/test_updating.py`` checks it against :func:`model.modal.compute_modes`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import scipy.linalg as sla
from scipy.optimize import linear_sum_assignment, lsq_linear
from scipy.stats import t as student_t

from model.modal import Location, LocationLike, compute_modes, location_rows
from model.parameters import _DIMENSIONS, ModelParameters
from model.system import RollerBatteryModel
from oma.modes import Mode, ModeSet

__all__ = [
    "UpdateParameter",
    "PARAMETERS",
    "parameter_names",
    "default_candidates",
    "apply_factors",
    "model_mode_set",
    "ParameterEstimate",
    "ModeMatch",
    "CandidateScore",
    "FitResult",
    "UpdateResult",
    "fit_parameters",
    "pair_modes",
    "shape_subspace_share",
    "update_parameters",
]

N_ROLLERS = 8


@dataclass(frozen=True)
class UpdateParameter:
    """One updatable quantity: a multiplicative factor on model parameters.

    Attributes
    ----------
    name : str
        ``K_1`` .. ``K_8``, ``K_all``, ``N0``, ``EI_beam``, ``rhoA_c``, ``m_battery``.
    bounds : tuple of float
        Smallest and largest factor (nominal = 1).
    acts_on : str
        Which model fields it multiplies.
    reason : str
        Why it may differ from the paper's value, and why these bounds.
    """

    name: str
    bounds: tuple[float, float]
    acts_on: str
    reason: str

    def __post_init__(self) -> None:
        lo, hi = self.bounds
        if not 0 < lo <= 1 <= hi:
            raise ValueError(f"parameter {self.name!r}: bounds must satisfy 0 < lo <= 1 <= hi, got {self.bounds}")


def _catalogue() -> dict[str, UpdateParameter]:
    out: dict[str, UpdateParameter] = {}
    for i in range(1, N_ROLLERS + 1):
        out[f"K_{i}"] = UpdateParameter(
            f"K_{i}", (0.25, 2.0), f"K_contact[{i - 1}]",
            "contact stiffness of roller P%d: its elastomer lining (wear, cracks, a flat, loss of "
            "preload in the balancer) is the part of the battery that changes in service; down to a "
            "quarter (the issue's worn lining, 0.5 in the foreign example, must lie inside, not on, "
            "the bound; below that the roller is all but lifted off the cable, another model), up "
            "to twice (a cold or aged, hardened lining)" % i)
    out["K_all"] = UpdateParameter(
        "K_all", (0.5, 2.0), "K_contact (all eight)",
        "every lining together: one compound, whose stiffness depends on temperature and ageing "
        "(elastomers stiffen markedly in the cold); the paper's 0.1074 is one fitted value")
    out["N0"] = UpdateParameter(
        "N0", (0.5, 2.0), "N0",
        "cable pretension at the tower: set by the tensioning counterweight but varying with the "
        "load on the line (cabins, passengers) and the deviation angle over the battery; within a "
        "factor two of the paper's value")
    out["EI_beam"] = UpdateParameter(
        "EI_beam", (0.5, 2.0), "beam stiffness block (equivalently every other stiffness / a and t_c / sqrt(a))",
        "the equivalent cantilever stands for the hoisting frame and its joints, an idealisation "
        "whose stiffness is known to a factor two at best; it mainly moves the beam mode")
    out["rhoA_c"] = UpdateParameter(
        "rhoA_c", (0.8, 1.25), "rhoA_c",
        "cable mass per length: a catalogue value of the rope (kg/m), known to a few %; +-25 % "
        "covers lubrication, wear and a different rope")
    out["m_battery"] = UpdateParameter(
        "m_battery", (0.8, 1.25), "m_P, m_A, m_B, m_t",
        "all lumped battery masses together (rollers, balancers, beams): from drawings, known to "
        "10-20 %; +-25 % covers added equipment and what the lumping leaves out")
    return out


#: the updatable parameters, by name
PARAMETERS: Mapping[str, UpdateParameter] = _catalogue()


def parameter_names() -> tuple[str, ...]:
    """Names of :data:`PARAMETERS`."""
    return tuple(PARAMETERS)


def default_candidates(*, masses: bool = True) -> tuple[tuple[str, ...], ...]:
    """The candidate parameter sets compared by leave-one-mode-out error.

    ``()`` (no change); each ``K_i``; ``K_all``; ``N0``; ``EI_beam``;
    ``rhoA_c`` and ``m_battery`` (with ``masses``); ``N0`` + each ``K_i``;
    ``N0 + K_all``, ``N0 + EI_beam``, ``K_all + EI_beam`` and ``K_all + N0 +
    EI_beam``. Local changes are single rollers (one worn lining), global
    ones the whole-battery factors; ``N0`` + one ``K_i`` covers a local change
    on top of a global one.
    """
    ks = tuple(f"K_{i}" for i in range(1, N_ROLLERS + 1))
    out: list[tuple[str, ...]] = [()]
    out += [(k,) for k in ks]
    out += [("K_all",), ("N0",), ("EI_beam",)]
    if masses:
        out += [("rhoA_c",), ("m_battery",)]
    out += [("N0", k) for k in ks]
    out += [("N0", "K_all"), ("N0", "EI_beam"), ("K_all", "EI_beam"), ("K_all", "N0", "EI_beam")]
    return tuple(out)


def _check_names(names: Iterable[str]) -> tuple[str, ...]:
    names = tuple(names)
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        raise KeyError(f"unknown update parameter(s) {unknown}; known: {list(PARAMETERS)}")
    if len(set(names)) != len(names):
        raise ValueError(f"parameter set {names} names a parameter twice")
    return names


def apply_factors(params: ModelParameters, factors: Mapping[str, float]) -> tuple[ModelParameters, float]:
    """Model parameters with factors applied, in the units of the updated structure.

    Parameters
    ----------
    params : ModelParameters
        The nominal parameters.
    factors : mapping of str to float
        Factor per name of :data:`PARAMETERS` (missing = 1).

    Returns
    -------
    params : ModelParameters
        Updated parameters. With ``EI_beam = a != 1`` they are nondimensional
        in the updated time unit ``t_c' = t_c / sqrt(a)`` (beam EI = 1 again):
        every field with a time dimension ``T^k`` is multiplied by
        ``a^(k/2)`` (stiffnesses, ``N0``, ``gravity`` / a; ``V_c`` / sqrt(a)).
        The beam's Galerkin basis keeps the nominal tip mass
        (``beam_tip_mass`` fixed), as it is a trial basis only.
    time_ratio : float
        ``t_c' / t_c = 1 / sqrt(a)``: nondimensional frequencies of the
        updated parameters divided by it are in the original units, and the
        updated time scale in s is ``time_ratio * t_c``.
    """
    for name, v in factors.items():
        if name not in PARAMETERS:
            raise KeyError(f"unknown update parameter {name!r}; known: {list(PARAMETERS)}")
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"factor of {name!r} must be finite and > 0, got {v}")
    g = {n: float(factors.get(n, 1.0)) for n in PARAMETERS}
    k = np.array(params.K_contact) * g["K_all"]
    k = k * np.array([g[f"K_{i}"] for i in range(1, N_ROLLERS + 1)])
    m = g["m_battery"]
    over: dict[str, Any] = {
        "K_contact": tuple(k),
        "N0": params.N0 * g["N0"],
        "rhoA_c": params.rhoA_c * g["rhoA_c"],
        "m_P": tuple(np.array(params.m_P) * m),
        "m_A": tuple(np.array(params.m_A) * m),
        "m_B": tuple(np.array(params.m_B) * m),
        "m_t": params.m_t * m,
        "beam_tip_mass": params.tip_mass_for_basis,
    }
    a = g["EI_beam"]
    if a != 1.0:
        for name, (_, t_exp, _) in _DIMENSIONS.items():
            if t_exp == 0 or name == "beam_tip_mass":
                continue
            value = over.get(name, getattr(params, name))
            scale = a ** (t_exp / 2.0)
            over[name] = tuple(v * scale for v in value) if isinstance(value, tuple) else value * scale
    return params.with_overrides(**over), 1.0 / math.sqrt(a)


def pair_modes(f_a: np.ndarray, f_b: np.ndarray, shapes_a: np.ndarray | None = None,
               shapes_b: np.ndarray | None = None, *, mac_weight: float = 0.5, max_frequency_error: float = 0.3,
               min_mac: float = 0.0) -> list[tuple[int, int, float]]:
    """:func:`oma.modes.compare_modes` on arrays: the same cost, assignment and limits.

    The updating loop pairs thousands of times; building two ``ModeSet``
    objects each time cost ten times the eigensolve. ``tests/model/test_updating.py``
    checks that both give the same pairs.

    Parameters
    ----------
    f_a : ndarray, shape (n_a,)
        Measured frequencies (any unit, > 0).
    f_b : ndarray, shape (n_b,)
        Model frequencies, same unit.
    shapes_a : ndarray, shape (n_a, n_points), optional
    shapes_b : ndarray, shape (n_b, n_points), optional
        Shapes at the same points (any scale); None pairs on frequencies only.
    mac_weight, max_frequency_error, min_mac : float
        As in :func:`oma.modes.compare_modes`.

    Returns
    -------
    list of (index_a, index_b, mac)
        0-based indices, sorted by ``index_a``; MAC NaN without shapes.
    """
    fa = np.asarray(f_a, dtype=float)
    fb = np.asarray(f_b, dtype=float)
    if fa.size == 0 or fb.size == 0:
        return []
    freq_cost = np.abs(np.log(fb[None, :] / fa[:, None])) / np.log1p(max_frequency_error)
    macs = np.full((fa.size, fb.size), np.nan)
    if shapes_a is not None and shapes_b is not None and np.size(shapes_a) and np.size(shapes_b):
        na = np.einsum("ij,ij->i", shapes_a, shapes_a)
        nb = np.einsum("ij,ij->i", shapes_b, shapes_b)
        if np.all(na > 0) and np.all(nb > 0):
            macs = (shapes_a @ shapes_b.T) ** 2 / np.outer(na, nb)
    w = mac_weight if np.all(np.isfinite(macs)) else 0.0
    cost = (1 - w) * freq_cost + w * (1 - np.nan_to_num(macs, nan=0.0))
    rows, cols = linear_sum_assignment(cost)
    out = []
    for i, j in zip(rows, cols):
        m = float(macs[i, j])
        if abs(fb[j] / fa[i] - 1) > max_frequency_error or (np.isfinite(m) and m < min_mac):
            continue
        out.append((int(i), int(j), m))
    return sorted(out)


class _Evaluator:
    """Frequencies and shapes of the model for given log factors (cached pieces, one eigensolve).

    The stiffness is ``G^T diag(K_i) G + N0 K_cable + a K_beam`` and the mass
    ``sum_p m_p J_p^T J_p + rhoA_c M_cable + M_beam`` with the pieces of the
    nominal :class:`RollerBatteryModel`; all parameters updated here enter
    linearly, so this is the model exactly (``EI_beam = a`` scales the beam
    block directly; frequencies are in the nominal units).
    """

    def __init__(self, params: ModelParameters, locations: Sequence[LocationLike] | None,
                 names: Sequence[str]) -> None:
        self.params = params.with_overrides(beam_tip_mass=params.tip_mass_for_basis)
        self.names = tuple(names)
        model = RollerBatteryModel(self.params)
        lay = model.layout
        n = lay.size
        self.G = model.contact_gradient(lay)
        J = model.point_jacobian(lay)
        self.JJ = np.einsum("pai,paj->pij", J, J)
        c, b = lay.cable, lay.beam
        self.Kc = np.zeros((n, n))
        self.Kc[np.ix_(c, c)] = model.mesh.stiffness / self.params.N0
        self.Mc = np.zeros((n, n))
        self.Mc[np.ix_(c, c)] = model.mesh.mass / self.params.rhoA_c
        self.Kb = np.zeros((n, n))
        self.Kb[np.ix_(b, b)] = model.beam.stiffness
        self.Mb = np.zeros((n, n))
        self.Mb[np.ix_(b, b)] = model.beam.mass
        self.k0 = np.array(self.params.K_contact)
        self.m0 = model.point_masses.copy()
        if locations is None:
            self.points: tuple[str, ...] = ()
            self.rows = np.zeros((0, n))
        else:
            self.points, self.rows = location_rows(model, lay, locations)
        self._cache: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

    def factors(self, x: np.ndarray) -> dict[str, float]:
        return {n: float(math.exp(v)) for n, v in zip(self.names, x)}

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(f, V, M, shapes)``: nondimensional frequencies (n,), mass-normalised DOF shapes
        (n_dof, n), mass matrix, and sensor shapes (n, n_points)."""
        key = tuple(np.round(np.asarray(x, dtype=float), 12))
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        g = {n: 1.0 for n in PARAMETERS}
        g.update(self.factors(np.asarray(x, dtype=float)))
        k = self.k0 * g["K_all"] * np.array([g[f"K_{i}"] for i in range(1, N_ROLLERS + 1)])
        K = self.G.T @ (k[:, None] * self.G) + (self.params.N0 * g["N0"]) * self.Kc + g["EI_beam"] * self.Kb
        m = self.m0 * g["m_battery"]
        M = np.einsum("p,pij->ij", m, self.JJ) + (self.params.rhoA_c * g["rhoA_c"]) * self.Mc + self.Mb
        w2, V = sla.eigh(K, M, check_finite=False)
        if np.any(w2 <= 0):
            raise RuntimeError(f"factors {g} make the model a mechanism ({int(np.sum(w2 <= 0))} "
                               "non-positive eigenvalues)")
        f = np.sqrt(w2) / (2.0 * np.pi)
        shapes = (V.T @ self.rows.T) if self.rows.size else np.zeros((len(f), 0))
        out = (f, V, M, shapes)
        if len(self._cache) > 4096:
            self._cache.clear()
        self._cache[key] = out
        return out


def model_mode_set(params: ModelParameters, factors: Mapping[str, float] | None = None,
                   locations: Sequence[LocationLike] | None = None, *, time_scale_s: float | None = None,
                   n_modes: int | None = 8) -> ModeSet:
    """The model's modes with factors applied, as a :class:`oma.modes.ModeSet`.

    Parameters
    ----------
    params : ModelParameters
    factors : mapping, optional
        Factors per name of :data:`PARAMETERS`.
    locations : sequence of Location, optional
        Sensor locations (:class:`model.modal.Location`, or tuples ``(name, at, fraction)``).
    time_scale_s : float, optional
        The *nominal* ``t_c`` in s: frequencies in Hz. Without it they are
        nondimensional in the nominal time unit.
    n_modes : int or None
        Lowest modes to include.
    """
    p, ratio = apply_factors(params, factors or {})
    t = ratio * (1.0 if time_scale_s is None else float(time_scale_s))
    return compute_modes(p).to_modeset(locations, time_scale_s=t, n_modes=n_modes)


def shape_subspace_share(shapes: np.ndarray, params: ModelParameters | None, locations: Sequence[LocationLike],
                         ) -> tuple[np.ndarray, int]:
    """How much of each measured shape any state of the model can produce at these sensors.

    The model's normal displacements at the sensors are ``R q`` (``R`` the
    location rows), so every model shape, whatever its parameters, lies in
    the column space of ``R``. Its dimension is the number of independent
    rigid-battery motions the layout sees (7 for the paper's: S7 = (S1 +
    S2) / 2, S8 = (S3 + S4) / 2 and S9 = (S7 + S8) / 2 hold for every mode
    of a rigid-stage battery). The share of a measured shape inside that
    space is the largest MAC it can reach with *any* model mode; a random
    shape has ``rank / n_sensors`` on average.

    Parameters
    ----------
    shapes : ndarray, shape (n_modes, n_sensors)
        Measured shapes, one per row, in the order of ``locations``.
    params : ModelParameters or None
        Geometry of the model (default: the paper's); K, N0 and masses do not enter.
    locations : sequence of Location
        One per sensor (column of ``shapes``; :class:`model.modal.Location`, or tuples).

    Returns
    -------
    share : ndarray, shape (n_modes,)
        ``|P s|^2 / |s|^2`` with ``P`` the projector on the column space of ``R``.
    rank : int
        Dimension of that space.
    """
    s = np.atleast_2d(np.asarray(shapes, dtype=float))
    model = RollerBatteryModel(params or ModelParameters())
    _, rows = location_rows(model, model.layout, locations)
    if s.shape[1] != rows.shape[0]:
        raise ValueError(f"shapes have {s.shape[1]} sensors but {rows.shape[0]} locations are given")
    U, sv, _ = np.linalg.svd(rows, full_matrices=False)
    rank = int(np.sum(sv > 1e-9 * sv[0]))
    U = U[:, :rank]
    share = np.sum((s @ U) ** 2, axis=1) / np.sum(s**2, axis=1)
    return share, rank


# ---------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class ParameterEstimate:
    """A fitted factor.

    Attributes
    ----------
    name : str
    before, after : float
        Factor on the nominal value (before = 1).
    std : float
        Standard deviation of ``after`` from the Jacobian and the residual
        variance (NaN with no residual degree of freedom).
    std_jackknife : float
        Delete-one-mode jackknife standard deviation (NaN if not computed).
    bounds : tuple of float
        Factor bounds.
    value_before, value_after : float or None
        Model value of a single-field parameter (``K_i``, ``N0``, ``rhoA_c``),
        in the model's nondimensional units; None for group factors.
    at_bound : bool
        The fit stopped on a bound (then ``std`` is not meaningful).
    """

    name: str
    before: float
    after: float
    std: float
    std_jackknife: float
    bounds: tuple[float, float]
    value_before: float | None
    value_after: float | None
    at_bound: bool

    def to_dict(self) -> dict[str, Any]:
        return {"before": self.before, "after": self.after, "std": self.std,
                "std_jackknife": self.std_jackknife, "bounds": list(self.bounds),
                "value_before": self.value_before, "value_after": self.value_after,
                "at_bound": self.at_bound, "acts_on": PARAMETERS[self.name].acts_on,
                "reason": PARAMETERS[self.name].reason}


@dataclass(frozen=True)
class ModeMatch:
    """One measured mode against its paired model mode before and after the update.

    Frequencies are in the measured set's unit (Hz, or nondimensional);
    ``model_*`` is None and ``mac_*`` NaN when the mode is unpaired;
    ``mac_*`` is NaN without shapes. ``model_mode_*`` are 1-based model mode numbers.
    """

    mode: int
    measured: float
    model_before: float | None
    model_after: float | None
    error_before_pct: float
    error_after_pct: float
    mac_before: float
    mac_after: float
    model_mode_before: int | None
    model_mode_after: int | None
    loo_error_pct: float

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class FitResult:
    """One parameter set fitted to a set of measured modes.

    Attributes
    ----------
    names : tuple of str
    factors : ndarray, shape (p,)
    std_log : ndarray, shape (p,)
        Standard deviation of ``ln(factor)`` (NaN without residual degree of freedom).
    at_bound : ndarray of bool, shape (p,)
    pairs : tuple of (int, int)
        (measured index, model index) pairs at the solution, 0-based.
    errors_pct : ndarray, shape (n_measured,)
        ``100 (f_model - f_measured) / f_measured`` per measured mode (NaN if unpaired).
    macs : ndarray, shape (n_measured,)
        MAC of each measured mode with its pair (NaN if unpaired or without shapes).
    model_frequencies : ndarray, shape (n_measured,)
        Frequency of the model mode paired with each measured mode (measured unit; NaN if unpaired).
    rms_pct : float
        RMS of ``errors_pct`` over the paired modes.
    n_iter : int
    converged : bool
    """

    names: tuple[str, ...]
    factors: np.ndarray
    std_log: np.ndarray
    at_bound: np.ndarray
    pairs: tuple[tuple[int, int], ...]
    errors_pct: np.ndarray
    macs: np.ndarray
    model_frequencies: np.ndarray
    rms_pct: float
    n_iter: int
    converged: bool

    @property
    def factor_dict(self) -> dict[str, float]:
        return {n: float(f) for n, f in zip(self.names, self.factors)}


@dataclass(frozen=True)
class CandidateScore:
    """A candidate parameter set: its fit and its leave-one-mode-out prediction.

    Attributes
    ----------
    parameters : tuple of str
    factors : dict of str to float
        Fitted on all modes.
    rms_fit_pct : float
    loo_rms_pct : float
        RMS over the measured modes of the error in predicting each mode from a
        fit to the others (an unpaired prediction counts as the pairing limit).
    loo_errors_pct : tuple of float
        Per measured mode.
    loo_factors : tuple of dict
        The factors of each leave-one-out fit.
    z : float
        Smallest ``|ln factor| / std(ln factor)`` over the set's parameters, the
        std being the larger of the Jacobian and the jackknife estimates (inf
        for the empty set): how clearly every factor differs from 1.
    eligible : bool
        ``z >= z_crit`` and every factor moved by ``min_change`` at least:
        only eligible sets can be chosen.
    z_crit : float
        The threshold it was held to (see ``false_alarm`` of :func:`update_parameters`).
    """

    parameters: tuple[str, ...]
    factors: dict[str, float]
    rms_fit_pct: float
    loo_rms_pct: float
    loo_errors_pct: tuple[float, ...]
    loo_factors: tuple[dict[str, float], ...]
    z: float = float("inf")
    eligible: bool = True
    z_crit: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {"parameters": list(self.parameters), "factors": self.factors,
                "rms_fit_pct": self.rms_fit_pct, "loo_rms_pct": self.loo_rms_pct,
                "loo_errors_pct": list(self.loo_errors_pct), "z": self.z, "z_crit": self.z_crit,
                "eligible": self.eligible}


@dataclass(frozen=True)
class UpdateResult:
    """Outcome of :func:`update_parameters`.

    Attributes
    ----------
    parameters : tuple of ParameterEstimate
        The chosen set (empty: no change).
    modes : tuple of ModeMatch
        Every measured mode.
    rms_before_pct, rms_after_pct : float
        RMS frequency error of the paired modes, nominal and updated model.
    loo_rms_pct : float
        Leave-one-mode-out RMS of the chosen set (= ``rms_before_pct`` for no change).
    rms_by_order_pct : float
        The nominal model paired by order (measured mode k with model mode k), for reference.
    candidates : tuple of CandidateScore
        Every set tried, in the order tried.
    selection : str
        Why the chosen set won.
    params_before, params_after : ModelParameters
        Nominal and updated model (``params_after`` in the updated time unit,
        see :func:`apply_factors`).
    time_ratio : float
        Updated over nominal ``t_c`` (1 unless ``EI_beam`` changed).
    units : str
        ``"Hz"`` or ``"nondimensional"``.
    time_scale_s : float or None
        Nominal ``t_c`` the Hz frequencies were converted with.
    settings : dict
        Pairing and selection settings.
    """

    parameters: tuple[ParameterEstimate, ...]
    modes: tuple[ModeMatch, ...]
    rms_before_pct: float
    rms_after_pct: float
    loo_rms_pct: float
    rms_by_order_pct: float
    candidates: tuple[CandidateScore, ...]
    selection: str
    params_before: ModelParameters = field(repr=False)
    params_after: ModelParameters = field(repr=False)
    time_ratio: float = 1.0
    units: str = "nondimensional"
    time_scale_s: float | None = None
    settings: dict = field(default_factory=dict)

    @property
    def chosen(self) -> tuple[str, ...]:
        """Names of the chosen parameters (empty: no change)."""
        return tuple(p.name for p in self.parameters)

    @property
    def factors(self) -> dict[str, float]:
        return {p.name: p.after for p in self.parameters}

    @property
    def rollers(self) -> tuple[int, ...]:
        """Roller numbers (1-8) whose own ``K_i`` was chosen."""
        return tuple(int(n[2:]) for n in self.chosen if n.startswith("K_") and n[2:].isdigit())

    @property
    def kind(self) -> str:
        """``"none"``, ``"local"`` (single rollers' ``K_i`` only), ``"global"`` (whole-structure
        factors only: ``K_all``, ``N0``, ``EI_beam``, masses) or ``"mixed"``."""
        if not self.chosen:
            return "none"
        local = len(self.rollers)
        if local == len(self.chosen):
            return "local"
        return "global" if local == 0 else "mixed"

    @property
    def loo_gain_pct(self) -> float:
        """``rms_before_pct - loo_rms_pct``: what the update predicts better on held-out modes."""
        return self.rms_before_pct - self.loo_rms_pct

    def candidate(self, names: Sequence[str]) -> CandidateScore:
        """The score of one candidate set (order of names irrelevant)."""
        want = set(names)
        for c in self.candidates:
            if set(c.parameters) == want:
                return c
        raise KeyError(f"candidate {tuple(names)} was not tried")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``update.json``)."""
        ranked = sorted(self.candidates, key=lambda c: c.loo_rms_pct)
        return {
            "units": self.units,
            "time_scale_s": self.time_scale_s,
            "updated_time_scale_s": None if self.time_scale_s is None else self.time_scale_s * self.time_ratio,
            "chosen": list(self.chosen),
            "kind": self.kind,
            "rollers": list(self.rollers),
            "selection": self.selection,
            "parameters": {p.name: p.to_dict() for p in self.parameters},
            "modes": [m.to_dict() for m in self.modes],
            "rms_before_pct": self.rms_before_pct,
            "rms_after_pct": self.rms_after_pct,
            "loo_rms_pct": self.loo_rms_pct,
            "loo_gain_pct": self.loo_gain_pct,
            "rms_by_order_pct": self.rms_by_order_pct,
            "candidates": [c.to_dict() for c in ranked],
            "settings": self.settings,
        }


# ---------------------------------------------------------------------------------------------
# fitting


class _Problem:
    """Measured modes + evaluator + pairing settings."""

    def __init__(self, measured: ModeSet, ev: _Evaluator, *, time_scale_s: float | None, mac_weight: float,
                 max_frequency_error: float, min_mac: float) -> None:
        self.measured = measured
        self.ev = ev
        self.t = 1.0 if time_scale_s is None else float(time_scale_s)
        self.mac_weight = mac_weight
        self.max_err = max_frequency_error
        self.min_mac = min_mac
        self.use_shapes = bool(measured.points) and np.all(np.isfinite(measured.shapes))
        if self.use_shapes:
            missing = [p for p in measured.points if p not in ev.points]
            if missing:
                raise KeyError(f"measured shapes at {missing} but no model location for them; "
                               f"locations: {list(ev.points)}")
        self.f_meas = measured.frequencies_hz
        self.s_meas = measured.shapes if self.use_shapes else np.zeros((len(measured), 0))
        self._cols = [ev.points.index(p) for p in measured.points] if self.use_shapes else []
        # model modes eligible for pairing: up to the pairing limit above the highest measured mode
        self.f_cap = float(self.f_meas.max()) * (1.0 + max_frequency_error) if len(self.f_meas) else 0.0

    def model_arrays(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Model frequencies in the measured unit (all modes) and shapes at the measured points."""
        f, _, _, shapes = self.ev(x)
        fh = f / self.t
        sh = shapes[:, self._cols] if self.use_shapes else np.zeros((len(f), 0))
        return fh, sh

    def pair(self, x: np.ndarray, subset: np.ndarray | None = None
             ) -> tuple[dict[int, tuple[int, float]], np.ndarray]:
        """{measured index: (model index, mac)} over ``subset`` of the measured modes, and model frequencies."""
        fh, sh = self.model_arrays(x)
        n = max(int(np.sum(fh <= self.f_cap)), min(len(self.f_meas), len(fh)))
        idx = np.arange(len(self.measured)) if subset is None else np.asarray(subset)
        pairs = pair_modes(self.f_meas[idx], fh[:n], self.s_meas[idx] if self.use_shapes else None,
                           sh[:n] if self.use_shapes else None, mac_weight=self.mac_weight,
                           max_frequency_error=self.max_err, min_mac=self.min_mac)
        return {int(idx[a]): (b, m) for a, b, m in pairs}, fh

    def residuals(self, x: np.ndarray, subset: np.ndarray) -> tuple[np.ndarray, dict]:
        pairs, fh = self.pair(x, subset)
        penalty = math.log1p(self.max_err)
        r = np.array([math.log(fh[pairs[i][0]] / self.f_meas[i]) if i in pairs else penalty for i in subset])
        return r, pairs

    def jacobian(self, x: np.ndarray, subset: np.ndarray, pairs: dict, h: float = 1e-4) -> np.ndarray:
        f0, V0, M0, _ = self.ev(x)
        J = np.zeros((len(subset), len(x)))
        for k in range(len(x)):
            xk = np.array(x, dtype=float)
            xk[k] += h
            f1, V1, _, _ = self.ev(xk)
            # follow each paired mode by its DOF shape (M-orthogonality), not by its rank
            overlap = np.abs(V1.T @ M0 @ V0)
            for row, i in enumerate(subset):
                if i not in pairs:
                    continue
                j = pairs[i][0]
                jj = int(np.argmax(overlap[:, j]))
                J[row, k] = (math.log(f1[jj]) - math.log(f0[j])) / h
        return J


def _fit(prob: _Problem, names: tuple[str, ...], subset: np.ndarray, x0: np.ndarray | None = None,
         max_iter: int = 40) -> FitResult:
    p = len(names)
    lo = np.array([math.log(PARAMETERS[n].bounds[0]) for n in names])
    hi = np.array([math.log(PARAMETERS[n].bounds[1]) for n in names])
    x = np.zeros(p) if x0 is None else np.clip(np.asarray(x0, dtype=float), lo, hi)
    r, pairs = prob.residuals(x, subset)
    cost = float(r @ r)
    n_iter, converged = 0, p == 0
    lam = 1e-3
    J = np.zeros((len(subset), p))
    while p and n_iter < max_iter:
        n_iter += 1
        J = prob.jacobian(x, subset, pairs)
        JTJ = J.T @ J
        scale = np.sqrt(np.maximum(np.diag(JTJ), 1e-12 * max(1.0, float(np.max(np.diag(JTJ))))))
        accepted = False
        for _ in range(8):
            A = np.vstack([J, math.sqrt(lam) * np.diag(scale)])
            b = np.concatenate([-r, np.zeros(p)])
            step = lsq_linear(A, b, bounds=(lo - x - 1e-15, hi - x + 1e-15)).x
            x_new = np.clip(x + step, lo, hi)
            r_new, pairs_new = prob.residuals(x_new, subset)
            cost_new = float(r_new @ r_new)
            if cost_new <= cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            converged = True  # no descent direction left within the bounds
            break
        # 1e-4 in ln(factor) is far below any standard deviation; Gauss-Newton with noisy
        # residuals converges only linearly here, so a tighter limit would buy nothing but iterations
        small = np.max(np.abs(x_new - x)) < 1e-4 or cost - cost_new <= 1e-4 * cost
        x, r, pairs, cost = x_new, r_new, pairs_new, cost_new
        lam = max(lam / 10.0, 1e-9)
        if small:
            converged = True
            break
    if p:
        J = prob.jacobian(x, subset, pairs)
    # errors and MACs of every measured mode (also those left out) at the solution
    all_pairs, fh = prob.pair(x)
    n_meas = len(prob.measured)
    err = np.full(n_meas, np.nan)
    macs = np.full(n_meas, np.nan)
    fm = np.full(n_meas, np.nan)
    for i, (j, m) in all_pairs.items():
        err[i] = 100.0 * (fh[j] - prob.f_meas[i]) / prob.f_meas[i]
        macs[i] = m
        fm[i] = fh[j]
    paired_fit = np.array([i for i in subset if i in pairs], dtype=int)
    rms = float(np.sqrt(np.mean(np.square(100.0 * np.expm1(r[np.isin(subset, paired_fit)]))))) \
        if paired_fit.size else float("nan")
    dof = len(paired_fit) - p
    std_log = np.full(p, np.nan)
    if p and dof > 0:
        rp = r[np.isin(subset, paired_fit)]
        s2 = float(rp @ rp) / dof
        cov = s2 * np.linalg.pinv(J.T @ J)
        std_log = np.sqrt(np.maximum(np.diag(cov), 0.0))
    at_bound = (x <= lo + 1e-6) | (x >= hi - 1e-6)
    pair_tuple = tuple(sorted((i, j) for i, (j, _) in all_pairs.items()))
    return FitResult(names, np.exp(x), std_log, at_bound, pair_tuple, err, macs, fm, rms, n_iter, converged)


def _as_mode_set(measured: ModeSet) -> ModeSet:
    if len(measured) == 0:
        raise ValueError("no measured modes to update against")
    if np.any(measured.frequencies_hz <= 0):
        raise ValueError("measured frequencies must be > 0")
    if measured.points and not np.all(np.isfinite(measured.shapes)):
        # shapes given for some modes only: pair on frequencies alone rather than guess
        return ModeSet(tuple(Mode(frequency_hz=m.frequency_hz, damping_ratio=m.damping_ratio,
                                  frequency_std_hz=m.frequency_std_hz) for m in measured), (), measured.source)
    return measured


def fit_parameters(measured: ModeSet, params: ModelParameters | None,
                   locations: Sequence[LocationLike] | None, names: Sequence[str], *,
                   time_scale_s: float | None = None, mac_weight: float = 0.5, max_frequency_error: float = 0.3,
                   min_mac: float = 0.0) -> FitResult:
    """Fit one parameter set to all measured modes (no selection, no leave-one-out).

    Parameters
    ----------
    measured : ModeSet
        Measured modes: ``frequency_hz`` in Hz with ``time_scale_s``, else
        nondimensional ``f t_c``; shapes (optional) at points named as in
        ``locations``.
    params : ModelParameters or None
        Nominal parameters (None = the paper's).
    locations : sequence of Location or None
        Sensor locations on the model (:class:`model.modal.Location`, or tuples).
    names : sequence of str
        Names of :data:`PARAMETERS` to fit.
    time_scale_s : float, optional
        Nominal ``t_c`` in s.
    mac_weight, max_frequency_error, min_mac : float
        Pairing settings of :func:`oma.modes.compare_modes`.

    Returns
    -------
    FitResult
    """
    names = _check_names(names)
    measured = _as_mode_set(measured)
    params = params or ModelParameters()
    ev = _Evaluator(params, locations, names)
    prob = _Problem(measured, ev, time_scale_s=time_scale_s, mac_weight=mac_weight,
                    max_frequency_error=max_frequency_error, min_mac=min_mac)
    return _fit(prob, names, np.arange(len(measured)))


def _loo(prob: _Problem, names: tuple[str, ...], full: FitResult) -> tuple[np.ndarray, list[dict[str, float]]]:
    n = len(prob.measured)
    errs = np.zeros(n)
    facs: list[dict[str, float]] = []
    cap = 100.0 * prob.max_err
    for i in range(n):
        if not names:
            e = full.errors_pct[i]
            errs[i] = cap if not np.isfinite(e) else e
            facs.append({})
            continue
        keep = np.array([k for k in range(n) if k != i])
        # started from the nominal model, as a fit that never saw mode i would be
        fit = _fit(prob, names, keep)
        e = fit.errors_pct[i]
        errs[i] = cap if not np.isfinite(e) else e
        facs.append(fit.factor_dict)
    return errs, facs


def update_parameters(
    measured: ModeSet,
    params: ModelParameters | None = None,
    locations: Sequence[LocationLike] | None = None,
    *,
    candidates: Sequence[Sequence[str]] | None = None,
    time_scale_s: float | None = None,
    mac_weight: float = 0.5,
    max_frequency_error: float = 0.3,
    min_mac: float = 0.0,
    selection_margin: float = 0.15,
    false_alarm: float = 0.05,
    min_z: float | None = None,
    min_change: float = 0.0,
) -> UpdateResult:
    """Update the model against measured modes, choosing the parameters by leave-one-mode-out error.

    Parameters
    ----------
    measured : ModeSet
        Measured modes: ``frequency_hz`` in Hz when ``time_scale_s`` is given,
        nondimensional ``f t_c`` otherwise; shapes optional (an empty
        ``points`` tuple pairs on frequencies only), at points named as the
        ``locations``.
    params : ModelParameters, optional
        Nominal model (default: the paper's).
    locations : sequence of Location, optional
        Where each sensor sits (:class:`model.modal.Location`, or tuples
        ``(sensor, model points, fraction)``); needed for shapes.
    candidates : sequence of sequences of str, optional
        Parameter sets to compare (names of :data:`PARAMETERS`); default
        :func:`default_candidates`. The empty set (no change) is always added.
    time_scale_s : float, optional
        Nominal ``t_c`` in s.
    mac_weight : float
        Weight of the shape term in the pairing cost (0 = frequencies only).
    max_frequency_error : float
        Largest relative frequency difference of a pair (0.3 = 30 %); a
        leave-one-out prediction left unpaired counts as this error.
    min_mac : float
        Smallest MAC of a pair.
    false_alarm : float
        Family-wise probability that a nominal structure with noisy modes gets
        an update: a candidate is eligible only if each of its factors differs
        from 1 by at least ``z_crit`` standard deviations (the larger of the
        Jacobian and jackknife estimates), ``z_crit`` the Student-t quantile
        ``1 - false_alarm / (2 n_tests)`` with the fit's residual degrees of
        freedom and ``n_tests`` the number of candidates tried (Bonferroni).
        Without it, a roller whose ``K_i`` moves one mode alone "explains"
        that mode's noise, and among 25 candidates one always does.
    min_z : float, optional
        A fixed ``z_crit`` instead.
    min_change : float
        A candidate is eligible only if each factor differs from 1 by at least
        this fraction (``|ln f| >= ln(1 + min_change)``); e.g. 0.15 for a
        structure known to differ from the model by a few % everywhere.
    selection_margin : float
        Starting from no change, the best eligible candidate of each size (in
        order of size) replaces the current choice only if its
        ``loo_rms_pct`` is below ``(1 - selection_margin)`` times the current
        choice's.

    Returns
    -------
    UpdateResult
    """
    measured = _as_mode_set(measured)
    params = params or ModelParameters()
    if not 0 <= selection_margin < 1:
        raise ValueError(f"selection_margin must be in [0, 1), got {selection_margin}")
    cands = [tuple(c) for c in (default_candidates() if candidates is None else candidates)]
    if () not in cands:
        cands.insert(0, ())
    seen: list[tuple[str, ...]] = []
    for c in cands:
        _check_names(c)
        if not any(set(c) == set(s) for s in seen):
            seen.append(c)
    cands = seen
    names_all = tuple(dict.fromkeys(n for c in cands for n in c))
    ev = _Evaluator(params, locations, names_all)
    prob = _Problem(measured, ev, time_scale_s=time_scale_s, mac_weight=mac_weight,
                    max_frequency_error=max_frequency_error, min_mac=min_mac)
    n = len(measured)
    everything = np.arange(n)

    def in_full(c: tuple[str, ...]) -> _Problem:
        return prob if c == names_all else _Problem(measured, _sub_evaluator(ev, c), time_scale_s=time_scale_s,
                                                     mac_weight=mac_weight, max_frequency_error=max_frequency_error,
                                                     min_mac=min_mac)

    n_tests = max(1, sum(1 for c in cands if c))
    if min_change < 0:
        raise ValueError(f"min_change must be >= 0, got {min_change}")

    def big_enough(factors: np.ndarray) -> bool:
        return bool(np.all(np.abs(np.log(factors)) >= math.log1p(min_change) - 1e-12))

    scores: list[CandidateScore] = []
    fits: dict[tuple[str, ...], tuple[FitResult, list[dict[str, float]]]] = {}
    for c in cands:
        pr = in_full(c)
        full = _fit(pr, c, everything)
        loo_err, loo_fac = _loo(pr, c, full)
        fits[c] = (full, loo_fac)
        z = float("inf")
        for k, name in enumerate(c):
            sd = max(float(full.std_log[k]) if np.isfinite(full.std_log[k]) else np.inf, _jackknife_log(loo_fac, name))
            z = min(z, abs(math.log(full.factors[k])) / sd if sd > 0 else np.inf)
        dof = int(np.sum(np.isfinite(full.errors_pct))) - len(c)
        if min_z is not None:
            z_crit = float(min_z)
        else:
            z_crit = float(student_t.ppf(1.0 - false_alarm / (2.0 * n_tests), dof)) if dof >= 1 else np.inf
        scores.append(CandidateScore(c, full.factor_dict, full.rms_pct,
                                     float(np.sqrt(np.mean(np.square(loo_err)))),
                                     tuple(float(e) for e in loo_err), tuple(loo_fac), z,
                                     bool(z >= z_crit and big_enough(full.factors)),
                                     z_crit if c else float("nan")))

    chosen, why = _select(scores, selection_margin)
    full, loo_fac = fits[chosen.parameters]
    before = fits[()][0]
    ests = []
    for k, name in enumerate(chosen.parameters):
        fac = float(full.factors[k])
        std_jk = fac * _jackknife_log(loo_fac, name)
        vb = _field_value(params, name)
        ests.append(ParameterEstimate(name, 1.0, fac, float(fac * full.std_log[k]), std_jk,
                                      PARAMETERS[name].bounds, vb, None if vb is None else vb * fac,
                                      bool(full.at_bound[k])))
    params_after, ratio = apply_factors(params, full.factor_dict)
    mode_rows = []
    f_after = full.model_frequencies
    by_b = dict(before.pairs)
    by_a = dict(full.pairs)
    for i in range(n):
        mode_rows.append(ModeMatch(
            mode=i + 1, measured=float(prob.f_meas[i]),
            model_before=None if i not in by_b else float(before.model_frequencies[i]),
            model_after=None if i not in by_a else float(f_after[i]),
            error_before_pct=float(before.errors_pct[i]), error_after_pct=float(full.errors_pct[i]),
            mac_before=float(before.macs[i]), mac_after=float(full.macs[i]),
            model_mode_before=None if i not in by_b else by_b[i] + 1,
            model_mode_after=None if i not in by_a else by_a[i] + 1,
            loo_error_pct=float(chosen.loo_errors_pct[i])))
    f0, *_ = ev(np.zeros(len(names_all)))
    k = min(n, len(f0))
    order_err = 100.0 * (f0[:k] / prob.t - prob.f_meas[:k]) / prob.f_meas[:k]
    settings = {"mac_weight": mac_weight if prob.use_shapes else 0.0, "shapes_used": bool(prob.use_shapes),
                "max_frequency_error": max_frequency_error, "min_mac": min_mac,
                "selection_margin": selection_margin, "false_alarm": false_alarm, "min_z": min_z,
                "min_change": min_change, "n_candidates": len(scores),
                "locations": None if locations is None else [Location.of(loc).to_list() for loc in locations]}
    return UpdateResult(
        parameters=tuple(ests), modes=tuple(mode_rows), rms_before_pct=before.rms_pct, rms_after_pct=full.rms_pct,
        loo_rms_pct=chosen.loo_rms_pct, rms_by_order_pct=float(np.sqrt(np.mean(order_err ** 2))),
        candidates=tuple(scores), selection=why, params_before=params, params_after=params_after,
        time_ratio=ratio, units="nondimensional" if time_scale_s is None else "Hz",
        time_scale_s=time_scale_s, settings=settings)


def _jackknife_log(loo_factors: Sequence[Mapping[str, float]], name: str) -> float:
    """Delete-one jackknife standard deviation of ``ln(factor)`` over the leave-one-out fits."""
    n = len(loo_factors)
    if n < 2:
        return float("nan")
    v = np.array([math.log(d[name]) for d in loo_factors])
    return float(math.sqrt((n - 1) / n * np.sum((v - v.mean()) ** 2)))


def _sub_evaluator(ev: _Evaluator, names: tuple[str, ...]) -> _Evaluator:
    """The same stored pieces with another parameter order (no rebuild)."""
    sub = object.__new__(_Evaluator)
    sub.__dict__.update(ev.__dict__)
    sub.names = names
    sub._cache = {}
    return sub


def _field_value(params: ModelParameters, name: str) -> float | None:
    if name.startswith("K_") and name[2:].isdigit():
        return float(params.K_contact[int(name[2:]) - 1])
    if name in ("N0", "rhoA_c"):
        return float(getattr(params, name))
    return None


def _select(scores: Sequence[CandidateScore], margin: float) -> tuple[CandidateScore, str]:
    """Fewest parameters unless more parameters predict held-out modes clearly better.

    Among eligible candidates (``CandidateScore.eligible``), the best of each
    size is taken in order of size; a larger set replaces the current choice
    (at first: no change) only if its leave-one-out RMS is below
    ``(1 - margin)`` times the current one.
    """
    def label(s: CandidateScore) -> str:
        return "+".join(s.parameters) or "no change"

    by_size: dict[int, CandidateScore] = {}
    for s in scores:
        k = len(s.parameters)
        if (k == 0 or s.eligible) and (k not in by_size or s.loo_rms_pct < by_size[k].loo_rms_pct):
            by_size[k] = s
    none = by_size[0]
    chosen = none
    for k in sorted(by_size):
        if k and by_size[k].loo_rms_pct < (1.0 - margin) * chosen.loo_rms_pct:
            chosen = by_size[k]
    best = min(scores, key=lambda s: s.loo_rms_pct)
    notes = []
    if best is not chosen:
        if not best.eligible and not best.z >= best.z_crit:
            notes.append(f"{label(best)} ({best.loo_rms_pct:.2f} %) has a factor only {best.z:.1f} standard "
                         f"deviations from 1 (needs {best.z_crit:.1f})")
        elif not best.eligible:
            notes.append(f"{label(best)} ({best.loo_rms_pct:.2f} %) changes a factor by less than min_change")
        else:
            notes.append(f"{label(best)} ({best.loo_rms_pct:.2f} %) has more parameters and is not "
                         f"{100 * margin:.0f} % better")
    if chosen is none:
        why = (f"no change: no eligible candidate predicts left-out modes {100 * margin:.0f} % better than the "
               f"nominal model (LOO {none.loo_rms_pct:.2f} %)")
    else:
        others = [s for s in scores if s is not chosen and s.eligible and s.parameters
                  and len(s.parameters) <= len(chosen.parameters)]
        why = (f"{label(chosen)}: leave-one-mode-out RMS {chosen.loo_rms_pct:.2f} % against "
               f"{none.loo_rms_pct:.2f} % with no change (z = {chosen.z:.1f})")
        if others:
            second = min(others, key=lambda s: s.loo_rms_pct)
            why += f"; next eligible with as many parameters or fewer: {label(second)} {second.loo_rms_pct:.2f} %"
    if notes:
        why += "; " + "; ".join(notes)
    return chosen, why
