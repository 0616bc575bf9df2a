"""Response of the linear cabin-free model to broadband (ambient) forcing.

For making synthetic operational data with known modal truth: white-noise
forces (piecewise constant over each sample, i.e. zero-order hold) act along
the battery normal e2 at chosen model points and/or on chosen DOFs; the
output is the acceleration along e2 at sensor locations (the same location
tuples as :meth:`model.modal.ModelModes.to_modeset`).

The linear system ``M q'' + C q' + K q = F u`` is discretised exactly for a
zero-order-hold input (matrix exponential of the augmented state matrix), then
run mode by mode in the diagonalised discrete state space with
``scipy.signal.lfilter`` (first-order complex recursions, C speed) in blocks,
so long records cost O(n_samples) memory per block only. The accelerations
``R M^-1 (F u - K q - C q')`` are exact at the sample instants.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
import scipy.linalg as sla
from scipy.signal import lfilter

from model.kinematics import POINT_NAMES
from model.modal import location_rows
from model.parameters import ModelParameters, Scales
from model.system import RollerBatteryModel

__all__ = ["AmbientResponse", "simulate_ambient", "ROLLER_INPUTS"]

#: default inputs: a force along e2 at every roller contact point
ROLLER_INPUTS: tuple[str, ...] = tuple(f"P{i}" for i in range(1, 9))


@dataclass(frozen=True)
class AmbientResponse:
    """Accelerations along e2 at sensor locations.

    Attributes
    ----------
    names : tuple of str
        Location names.
    accelerations : ndarray, shape (n_locations, n_samples)
        Nondimensional accelerations (unit ``L_b / t_c^2``), time on the last axis.
    sample_rate : float
        Samples per unit of nondimensional time.
    forces : ndarray, shape (n_inputs, n_samples) or None
        The input forces (nondimensional) when requested.
    """

    names: tuple[str, ...]
    accelerations: np.ndarray
    sample_rate: float
    forces: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.accelerations.ndim != 2 or self.accelerations.shape[0] != len(self.names):
            raise ValueError(f"accelerations {self.accelerations.shape} do not match {len(self.names)} names")

    @property
    def t(self) -> np.ndarray:
        """Nondimensional sample times, shape (n_samples,)."""
        return np.arange(self.accelerations.shape[1]) / self.sample_rate

    def to_si(self, scales: Scales) -> tuple[np.ndarray, float]:
        """Accelerations in m/s^2 and the sample rate in Hz."""
        return (self.accelerations * scales.length_m / scales.time_s**2,
                self.sample_rate / scales.time_s)


def _input_matrix(model: RollerBatteryModel, inputs: Sequence[str]) -> np.ndarray:
    lay = model.layout
    R = model.normal_rows(lay)
    cols = []
    for name in inputs:
        if name in POINT_NAMES:
            cols.append(R[POINT_NAMES.index(name)])      # generalised force of a unit force along e2
        elif name in lay.names:
            cols.append(np.eye(lay.size)[lay.index(name)])
        elif name == "v_tip":
            v = np.zeros(lay.size)
            v[lay.beam] = model.beam.tip
            cols.append(v)
        else:
            raise KeyError(f"unknown input {name!r}: use a model point {POINT_NAMES}, a DOF name or 'v_tip'")
    return np.array(cols).T


def simulate_ambient(params: ModelParameters | RollerBatteryModel | None,
                     locations: Iterable[Sequence], *, n_samples: int, sample_rate: float,
                     inputs: Sequence[str] = ROLLER_INPUTS, force_std: float | Sequence[float] = 1e-5,
                     seed: int | np.random.Generator | None = 0, block: int = 65536,
                     return_forces: bool = False) -> AmbientResponse:
    """Accelerations at sensor locations under white-noise forcing.

    Parameters
    ----------
    params : ModelParameters or RollerBatteryModel or None
        The model (None = the paper's parameters).
    locations : iterable of tuples
        ``(name, at)`` / ``(name, at, fraction)`` as in :mod:`model.modal`.
    n_samples : int
        Record length.
    sample_rate : float
        Samples per unit nondimensional time (``fs_hz * t_c``; 1 kHz with
        ``t_c = 0.01157`` s is 11.57). Must exceed twice the highest model
        frequency of interest; the forcing is white up to its Nyquist frequency.
    inputs : sequence of str
        Where the forces act: model points (force along e2), DOF names
        (generalised force) or ``"v_tip"``. Default: the eight rollers.
    force_std : float or sequence
        Standard deviation of each input's piecewise-constant force
        (nondimensional force), one value or one per input.
    seed : int or Generator or None
        Random source.
    block : int
        Samples per processing block.
    return_forces : bool
        Keep the input forces in the result.

    Returns
    -------
    AmbientResponse
    """
    model = params if isinstance(params, RollerBatteryModel) else RollerBatteryModel(params)
    if n_samples < 1 or not sample_rate > 0:
        raise ValueError(f"need n_samples >= 1 and sample_rate > 0, got {n_samples}, {sample_rate}")
    names, Rloc = location_rows(model, model.layout, locations)
    F = _input_matrix(model, inputs)
    std = np.broadcast_to(np.asarray(force_std, dtype=float), (F.shape[1],))
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    M, K, C = model.M, model.K, model.C
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    B = np.vstack([np.zeros((n, F.shape[1])), Minv @ F])
    Cy = Rloc @ np.hstack([-Minv @ K, -Minv @ C])
    Dy = Rloc @ Minv @ F
    dt = 1.0 / sample_rate
    # exact zero-order-hold discretisation
    m = A.shape[0]
    aug = np.zeros((m + B.shape[1], m + B.shape[1]))
    aug[:m, :m] = A * dt
    aug[:m, m:] = B * dt
    E = sla.expm(aug)
    Ad, Bd = E[:m, :m], E[:m, m:]
    lam, W = np.linalg.eig(Ad)
    Winv = np.linalg.inv(W)
    G = Winv @ Bd                     # modal input matrix
    CyW = Cy @ W
    acc = np.empty((len(names), n_samples))
    forces = np.empty((F.shape[1], n_samples)) if return_forces else None
    zi = np.zeros(m, dtype=complex)   # modal states z_k (x_k = W z_k)
    for start in range(0, n_samples, block):
        stop = min(start + block, n_samples)
        u = rng.standard_normal((F.shape[1], stop - start)) * std[:, None]
        g = G @ u                     # (m, nb)
        z = np.empty_like(g)
        # z_k = lam z_{k-1} + g_{k-1}: one first-order recursion per mode. With b = [0, 1],
        # a = [1, -lam] the transposed direct form has y[0] = zi and final state z_{k+1}.
        for i in range(m):
            z[i], zf = lfilter([0.0, 1.0], [1.0, -lam[i]], g[i], zi=[zi[i]])
            zi[i] = zf[0]
        acc[:, start:stop] = np.real(CyW @ z) + Dy @ u
        if forces is not None:
            forces[:, start:stop] = u
    return AmbientResponse(names=names, accelerations=acc, sample_rate=float(sample_rate), forces=forces)
