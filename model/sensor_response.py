"""The model's transit responses at the battery sensors, in SI units (m/s^2, rad/s, s).

Two responses, both from rest and sampled at the logger rate:

* :func:`transit_at_sensors`: one cabin crossing this battery and the ring-down
  after it (:func:`model.transit.simulate_transits`: grip kinematics, cabin
  load, nonlinear during the crossing);
* :func:`opposite_transit_at_sensors`: a cabin crossing the *other* battery of
  the tower (the opposite travel direction, ``phi_R`` mirrored), whose load
  reaches this battery through the hoisting frame they share. The paper's
  Fig. 21 shows the secondary spikes this gives and its model leaves out. The
  other battery's crossing is simulated on its own, and the load it puts on
  its hoisting-beam tip, ``k_tip v_tip(t)``, is applied to this battery's
  beam tip (:func:`model.ambient.forced_response`). The share of that load
  that the frame passes across, the coupling ``alpha``, is not in the paper;
  the response is returned for ``alpha = 1``.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np

from model.ambient import forced_response, tip_stiffness
from model.modal import Location, LocationLike
from model.parameters import ModelParameters, Scales
from model.transit import simulate_transits

__all__ = ["transit_at_sensors", "opposite_transit_at_sensors"]

#: free oscillation kept after the grip leaves the span (s): > 3 time constants of a 5 Hz, 5 % mode
TAIL_S = 4.0


def _weights(at: Sequence[str], fraction: float) -> tuple[float, ...]:
    return (1.0,) if len(at) == 1 else (1.0 - fraction, fraction)


def _rigid_body_dof(names: Sequence[str]) -> str | None:
    """The rotation DOF of the rigid body a sensor sits on (roller pair, stage, battery)."""
    first = names[0]
    if first.startswith("P"):
        return f"theta_A{(int(first[1:]) + 1) // 2}"
    if first.startswith("A"):
        return f"theta_B{(int(first[1:]) + 1) // 2}"
    if first.startswith("B") or first == "C":
        return "theta_C"
    return None


def transit_at_sensors(params: ModelParameters, locations: Sequence[LocationLike],
                       scales: Scales, *, tail_s: float = TAIL_S) -> tuple[np.ndarray, np.ndarray, float]:
    """One cabin crossing this battery, at the sensors.

    Parameters
    ----------
    params : ModelParameters
        ``phi_R`` signed for the acquisition direction.
    locations : sequence of Location
        Where each sensor sits (e.g. ``Location("S01", ("P1", "A1"), 0.5)``; tuples are taken too).
    scales : Scales
        With the cable speed and the logger rate (``cable_speed_m_s``,
        ``sample_rate_hz``).
    tail_s : float
        Ring-down kept after the grip leaves (s).

    Returns
    -------
    acc : ndarray, shape (n_sensors, n_samples)
        Normal acceleration (m/s^2), sample 0 at the grip's entry.
    rate : ndarray, shape (n_sensors, n_samples)
        Angular rate of the rigid body under each sensor (rad/s; 0 where none).
    crossing_s : float
        Time the grip needs to cross the span (s).

    Notes
    -----
    A simulation takes about 2.2 s of CPU on a slow 2-core VM (the 10-minute dump's crossing; 7.8 s before
    the integrator evaluated each state from precomputed factors); the last few are kept (same parameters,
    locations and scales give the same read-only arrays).
    """
    return _transit(params, _key(locations), scales, float(tail_s))


def _key(locations: Sequence[LocationLike]) -> tuple[Location, ...]:
    return tuple(map(Location.of, locations))


def _frozen(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


@lru_cache(maxsize=8)
def _transit(params: ModelParameters, locations: tuple[Location, ...], scales: Scales,
             tail_s: float) -> tuple[np.ndarray, np.ndarray, float]:
    sim = simulate_transits(params, n_cabins=1, speed=scales.speed_nd, tail=tail_s / scales.time_s,
                            sample_rate=scales.rate_nd, wire_force=0.0)
    acc = np.zeros((len(locations), sim.t.size))
    rate = np.zeros_like(acc)
    for k, loc in enumerate(locations):
        names = loc.at
        acc[k] = sum(w * sim[f"acc_{n}"] for w, n in zip(_weights(names, loc.fraction), names))
        acc[k] *= scales.acceleration_unit_m_s2
        body = _rigid_body_dof(names)
        if body is not None:
            rate[k] = np.gradient(sim[body], sim.t) / scales.time_s
    crossing = (sim.transits[0][1] - sim.transits[0][0]) * scales.time_s
    _frozen(acc, rate)
    return acc, rate, float(crossing)


def opposite_transit_at_sensors(params: ModelParameters, locations: Sequence[LocationLike],
                                scales: Scales, *, tail_s: float = TAIL_S) -> np.ndarray:
    """A cabin crossing the tower's other battery, felt at this battery's sensors through the frame (alpha = 1).

    Parameters
    ----------
    params : ModelParameters
        This battery's parameters (``phi_R`` signed for its direction); the
        other battery is the same with ``phi_R`` mirrored.
    locations, scales, tail_s
        As in :func:`transit_at_sensors`.

    Returns
    -------
    ndarray, shape (n_sensors, n_samples)
        Normal acceleration (m/s^2), sample 0 at the other grip's entry, for
        the whole tip load passed across (scale it by the coupling); read-only.
    """
    return _opposite(params, _key(locations), scales, float(tail_s))


@lru_cache(maxsize=8)
def _opposite(params: ModelParameters, locations: tuple[Location, ...], scales: Scales, tail_s: float) -> np.ndarray:
    other = params.with_overrides(phi_R=-params.phi_R)
    sim = simulate_transits(other, n_cabins=1, speed=scales.speed_nd, tail=tail_s / scales.time_s,
                            sample_rate=scales.rate_nd, wire_force=0.0)
    load = tip_stiffness(other) * sim["v_tip"]
    resp = forced_response(params, list(locations), load[None, :], sample_rate=scales.rate_nd, inputs=("v_tip",))
    acc = resp.accelerations * scales.acceleration_unit_m_s2
    _frozen(acc)
    return acc
