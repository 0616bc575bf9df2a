"""Eigenanalysis of the roller battery without the cabin (paper Section 5.1, Table 4).

:func:`compute_modes` solves ``K phi = omega^2 M phi`` with the linear matrices
of :class:`model.system.RollerBatteryModel` and returns a :class:`ModelModes`:
nondimensional frequencies ``f = omega / (2 pi)`` (time unit t_c), shapes over
all DOFs, kinetic-energy shares per DOF group, the dominant group, and the
shapes at sensor locations as an :class:`oma.modes.ModeSet` so identified and
predicted modes are compared by :func:`oma.modes.compare_modes`.

Sensor locations are :class:`Location` records ``(name, at, fraction)`` (plain
tuples of the same order are accepted wherever a location is): ``at`` is one
model point (``"A1"``) or two (``("P1", "A1")``) with ``fraction`` 0 at the
first and 1 at the second. The shape component is the displacement along the battery
normal e2 (the acceleration shape is the same), linearised about the
reference; between two points the displacement is interpolated linearly,
which is exact when both points are on the same rigid body (e.g. P1 and A1 on
roller pair 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence, Union

import numpy as np

from model.kinematics import POINT_NAMES
from model.parameters import ModelParameters
from model.system import DOF_GROUPS, DofLayout, RollerBatteryModel
from oma.modes import Body, Method, Mode, ModeSet, normalise_shape

__all__ = [
    "ModelModes", "compute_modes", "format_modes_table", "location_rows", "Location", "LocationLike",
    "NONDIMENSIONAL_SOURCE",
]

#: the ModeSet ``source`` used when frequencies are nondimensional (no time scale)
NONDIMENSIONAL_SOURCE = "model:nondimensional (frequency_hz holds f = omega t_c / 2 pi)"

@dataclass(frozen=True)
class Location:
    """Where a sensor sits on the model: at one model point, or between two at a fraction.

    Attributes
    ----------
    name : str
        The sensor's name (e.g. ``"S01"``), the point name of its shape component.
    at : tuple of str
        One model point (``("A1",)``) or two (``("P1", "A1")``), among
        :data:`model.kinematics.POINT_NAMES`; a single name is taken as one point.
    fraction : float
        0 at the first point, 1 at the second (needed with two points; 0 with
        one). NaN or None: not given.

    Raises
    ------
    ValueError
        No point or more than two, a fraction outside [0, 1], two points without
        a fraction or one point with a non-zero fraction.
    KeyError
        An unknown model point.
    """

    name: str
    at: tuple[str, ...]
    fraction: float = math.nan

    def __post_init__(self) -> None:
        name = str(self.name)
        at = (self.at,) if isinstance(self.at, str) else tuple(str(a) for a in self.at)
        frac = self.fraction
        given = frac is not None and not (isinstance(frac, float) and math.isnan(frac))
        if len(at) == 1:
            if given and frac != 0:
                raise ValueError(f"location {name!r}: a fraction needs two points, got at={at}")
            frac = 0.0
        elif len(at) == 2:
            if not given:
                raise ValueError(f"location {name!r}: between {at} needs a fraction in [0, 1]")
            frac = float(frac)
            if not 0.0 <= frac <= 1.0:
                raise ValueError(f"location {name!r}: fraction must be in [0, 1], got {frac}")
        else:
            raise ValueError(f"location {name!r}: 'at' must name one or two points, got {at}")
        for a in at:
            if a not in POINT_NAMES:
                raise KeyError(f"location {name!r}: unknown model point {a!r}; known: {POINT_NAMES}")
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "at", at)
        object.__setattr__(self, "fraction", float(frac))

    @classmethod
    def of(cls, loc: "LocationLike") -> "Location":
        """A Location from a Location, a tuple ``(name, at)`` / ``(name, at, fraction)``, or a placement.

        A placement is any object with ``name``, ``at`` and ``fraction``
        (duck-typed: :class:`sensors.SensorPlacement`, whose package model/
        does not import; a fraction of 0 between two points is taken as given).
        """
        if isinstance(loc, Location):
            return loc
        if isinstance(loc, (tuple, list)):
            if len(loc) not in (2, 3):
                raise ValueError(f"a location is (name, at) or (name, at, fraction), got {loc!r}")
            return cls(loc[0], loc[1], loc[2] if len(loc) == 3 else math.nan)
        if all(hasattr(loc, k) for k in ("name", "at", "fraction")):
            return cls(loc.name, loc.at, float(loc.fraction or 0.0))
        raise ValueError(f"a location is a Location, (name, at[, fraction]) or a placement, got {loc!r}")

    def to_list(self) -> list:
        """``[name, [points], fraction]`` (JSON)."""
        return [self.name, list(self.at), self.fraction]


#: what the functions taking sensor locations accept: a :class:`Location`, a tuple ``(name, at)`` or
#: ``(name, at, fraction)``, or a placement (anything with ``name``, ``at`` and ``fraction``)
LocationLike = Union[Location, tuple, Any]


def location_rows(model: RollerBatteryModel, layout: DofLayout,
                  locations: Iterable[LocationLike]) -> tuple[tuple[str, ...], np.ndarray]:
    """Rows mapping the DOFs to the normal (e2) displacement at each location.

    Parameters
    ----------
    model : RollerBatteryModel
    layout : DofLayout
    locations : iterable of Location
        Or tuples ``(name, at)`` / ``(name, at, fraction)`` (:class:`Location`).

    Returns
    -------
    names : tuple of str
    rows : ndarray, shape (n_locations, n_dofs)
    """
    R = model.normal_rows(layout)
    names, rows = [], []
    for loc in map(Location.of, locations):
        name, at, frac = loc.name, loc.at, loc.fraction
        r = R[POINT_NAMES.index(at[0])] * (1.0 - frac)
        if len(at) == 2:
            r = r + frac * R[POINT_NAMES.index(at[1])]
        names.append(name)
        rows.append(r)
    if len(set(names)) != len(names):
        raise ValueError(f"location names must be unique, got {names}")
    return tuple(names), np.array(rows).reshape(len(rows), layout.size)


@dataclass(frozen=True)
class ModelModes:
    """Undamped modes of the cabin-free model.

    Attributes
    ----------
    frequencies : ndarray, shape (n_modes,)
        Nondimensional frequencies ``f = omega t_c / (2 pi)``, ascending.
    shapes : ndarray, shape (n_modes, n_dofs)
        Mass-normalised shapes (``phi^T M phi = 1``) over all DOFs.
    dof_names : tuple of str
        DOF names in the paper's order.
    energy_shares : ndarray, shape (n_modes, n_groups)
        Kinetic-energy share of each group of :data:`model.system.DOF_GROUPS`.
    damping_ratios : ndarray, shape (n_modes,)
        Modal damping ratios realised by the model's damping matrix.
    model : RollerBatteryModel
        The model they come from (for sensor-location shapes).
    """

    frequencies: np.ndarray
    shapes: np.ndarray
    dof_names: tuple[str, ...]
    energy_shares: np.ndarray
    damping_ratios: np.ndarray
    model: RollerBatteryModel = field(repr=False)

    def __post_init__(self) -> None:
        if self.shapes.shape != (len(self.frequencies), len(self.dof_names)):
            raise ValueError(f"shapes {self.shapes.shape} do not match {len(self.frequencies)} "
                             f"modes x {len(self.dof_names)} DOFs")
        if np.any(np.diff(self.frequencies) < 0):
            raise ValueError("frequencies must be ascending")

    def __len__(self) -> int:
        return len(self.frequencies)

    @property
    def dominant_groups(self) -> tuple[str, ...]:
        """Group with the largest energy share, per mode."""
        return tuple(DOF_GROUPS[k] for k in np.argmax(self.energy_shares, axis=1))

    def frequencies_hz(self, time_scale_s: float) -> np.ndarray:
        """Frequencies in Hz for the time unit ``t_c`` (s)."""
        if not time_scale_s > 0:
            raise ValueError(f"time scale must be > 0 s, got {time_scale_s}")
        return self.frequencies / time_scale_s

    def location_shapes(self, locations: Iterable[LocationLike]) -> tuple[tuple[str, ...], np.ndarray]:
        """Normal displacement shapes at sensor locations, shape (n_modes, n_locations)."""
        names, rows = location_rows(self.model, self.model.layout, locations)
        return names, self.shapes @ rows.T

    def to_modeset(self, locations: Iterable[LocationLike] | None = None, time_scale_s: float | None = None,
                   n_modes: int | None = 8) -> ModeSet:
        """The modes as an :class:`oma.modes.ModeSet`.

        Parameters
        ----------
        locations : iterable of Location, optional
            Sensor locations (:class:`Location`, or tuples); ``None`` gives shapes over all DOFs
            (points = DOF names).
        time_scale_s : float, optional
            ``t_c`` in s. With it ``frequency_hz`` is in Hz and ``source`` is
            ``"model"``; without it ``frequency_hz`` holds the nondimensional
            ``f`` and ``source`` is :data:`NONDIMENSIONAL_SOURCE`.
        n_modes : int or None
            Lowest modes to include (None = all).

        Returns
        -------
        ModeSet
            Shapes unit-norm, sign: largest component positive (a shape that is
            zero at every location is kept as zeros); ``label`` = dominant group;
            ``damping_ratio`` = the model's modal ratio.
        """
        n = len(self) if n_modes is None else min(int(n_modes), len(self))
        if locations is None:
            names, shapes = self.dof_names, self.shapes
        else:
            names, shapes = self.location_shapes(locations)
        if time_scale_s is None:
            freqs, source = self.frequencies, NONDIMENSIONAL_SOURCE
        else:
            freqs, source = self.frequencies_hz(time_scale_s), "model"
        modes = []
        for r in range(n):
            s = shapes[r]
            s = normalise_shape(s) if np.linalg.norm(s) > 1e-14 * np.linalg.norm(self.shapes[r]) else np.zeros_like(s)
            modes.append(Mode(frequency_hz=float(freqs[r]), damping_ratio=float(self.damping_ratios[r]),
                              shape=s, mpc=1.0, method=Method.EIGEN, found_by=Method.EIGEN,
                              body=Body.BATTERY, label=self.dominant_groups[r]))
        return ModeSet(tuple(modes), tuple(names), source)

    def table(self, time_scale_s: float | None = None, n_modes: int | None = 8) -> list[dict]:
        """Rows ``{mode, frequency_nd, [frequency_hz], dominant_group, shares...}``."""
        n = len(self) if n_modes is None else min(int(n_modes), len(self))
        rows = []
        for r in range(n):
            row: dict = {"mode": r + 1, "frequency_nd": float(self.frequencies[r])}
            if time_scale_s is not None:
                row["frequency_hz"] = float(self.frequencies[r] / time_scale_s)
            row["dominant_group"] = self.dominant_groups[r]
            row["damping_ratio"] = float(self.damping_ratios[r])
            for g, e in zip(DOF_GROUPS, self.energy_shares[r]):
                row[f"share_{g}"] = float(e)
            rows.append(row)
        return rows


def format_modes_table(rows: Sequence[dict]) -> str:
    """Plain-text table of :meth:`ModelModes.table` rows (mode, f_nd, [f_Hz], dominant group)."""
    with_hz = bool(rows) and "frequency_hz" in rows[0]
    head = f"{'mode':>4}  {'frequency_nd':>12}" + (f"  {'frequency_hz':>12}" if with_hz else "") + \
        f"  {'dominant_group':<14}  {'damping':>7}"
    lines = [head]
    for r in rows:
        line = f"{r['mode']:>4}  {r['frequency_nd']:>12.5f}"
        if with_hz:
            line += f"  {r['frequency_hz']:>12.4f}"
        line += f"  {r['dominant_group']:<14}  {100 * r['damping_ratio']:>6.2f}%"
        lines.append(line)
    return "\n".join(lines)


def compute_modes(params: ModelParameters | RollerBatteryModel | None = None) -> ModelModes:
    """Eigenanalysis of the model without the cabin.

    Parameters
    ----------
    params : ModelParameters or RollerBatteryModel, optional
        Defaults to the paper's parameters. Passing a built model reuses its
        cached matrices.

    Returns
    -------
    ModelModes
        All ``7 + (ne - 1) + N_m`` modes (28 by default).
    """
    model = params if isinstance(params, RollerBatteryModel) else RollerBatteryModel(params)
    w2, V = model._eig
    if np.any(w2 <= 0):
        raise RuntimeError(f"the model has {int(np.sum(w2 <= 0))} non-positive eigenvalues: "
                           "a mechanism (check K_contact and N0)")
    shapes = V.T
    # deterministic sign: largest DOF component positive
    k = np.argmax(np.abs(shapes), axis=1)
    shapes = shapes * np.sign(shapes[np.arange(len(k)), k])[:, None]
    return ModelModes(
        frequencies=np.sqrt(w2) / (2.0 * np.pi),
        shapes=shapes,
        dof_names=model.layout.names,
        energy_shares=model.energy_shares(shapes),
        damping_ratios=model.modal_damping_ratios(),
        model=model,
    )
