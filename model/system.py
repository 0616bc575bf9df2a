"""Assembly of the model: DOFs, mass, stiffness and damping matrices.

Generalised coordinates in the paper's order (Eq. 16)::

    theta_A1..theta_A4, theta_B1, theta_B2, theta_C, [theta_cab, b_c,] p_2..p_ne, q_1..q_Nm

(``theta_cab`` and ``b_c`` only when the cabin is on the span).

Energies (Section 2.2.1), all exactly as written in the paper:

* battery: lumped masses at P_i, A_j, B_k with their full in-plane kinetic
  energy ``1/2 m |dr/dt|^2`` from the finite-rotation kinematics of Appendix A
  (:class:`model.kinematics.BatteryKinematics`), plus ``1/2 m_t v_tip'^2`` at C;
  no gravity potential (incremental dynamics about the loaded equilibrium);
* beam: Galerkin ``v(x) = sum q_k Phi_k(x)`` on tip-mass cantilever
  eigenfunctions (:mod:`model.beam`), ``v_tip = sum q_k Phi_k(1)``;
* cable: string elements, ``N0 / l`` stiffness, consistent mass;
* contact: ``1/2 K_i (Delta L_i - h_i)^2`` with ``Delta L_i = u_Pi . e2 - w_i``.

The linear mass matrix is ``sum_p m_p J_p^T J_p`` with the kinematic Jacobian
at the reference configuration (exactly the Hessian of the kinetic energy);
the linear stiffness is ``sum_i K_i g_i g_i^T`` with ``g_i = grad Delta L_i``
plus cable and beam (``Delta L_i = 0`` at the reference, so the second
derivatives of ``Delta L_i`` do not enter).

Damping: see :func:`damping_matrix`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg as sla

from model.beam import BeamBasis, beam_basis
from model.cable import CableMesh, cable_mesh
from model.kinematics import POINT_NAMES, BatteryKinematics, vertical_in_local
from model.parameters import ModelParameters

__all__ = ["DofLayout", "RollerBatteryModel", "DOF_GROUPS"]

#: DOF groups, in the order used for energy shares
DOF_GROUPS: tuple[str, ...] = ("theta_A", "theta_B", "theta_C", "cabin", "cable", "beam")


@dataclass(frozen=True)
class DofLayout:
    """Names and index sets of the generalised coordinates.

    Attributes
    ----------
    ne, n_beam : int
        Cable elements and beam functions.
    with_cabin : bool
        Whether ``theta_cab`` and ``b_c`` are present.
    """

    ne: int
    n_beam: int
    with_cabin: bool

    @cached_property
    def names(self) -> tuple[str, ...]:
        n = ["theta_A1", "theta_A2", "theta_A3", "theta_A4", "theta_B1", "theta_B2", "theta_C"]
        if self.with_cabin:
            n += ["theta_cab", "b_c"]
        n += [f"p_{k}" for k in range(2, self.ne + 1)]
        n += [f"q_{k}" for k in range(1, self.n_beam + 1)]
        return tuple(n)

    @property
    def size(self) -> int:
        return len(self.names)

    @property
    def battery(self) -> np.ndarray:
        """Indices of theta_A1..theta_C (7,)."""
        return np.arange(7)

    @property
    def cabin(self) -> np.ndarray:
        """Indices of theta_cab, b_c (2,) or empty."""
        return np.arange(7, 9) if self.with_cabin else np.arange(0)

    @property
    def cable(self) -> np.ndarray:
        """Indices of p_2..p_ne (ne - 1,)."""
        start = 9 if self.with_cabin else 7
        return np.arange(start, start + self.ne - 1)

    @property
    def beam(self) -> np.ndarray:
        """Indices of q_1..q_Nm."""
        start = self.cable[-1] + 1
        return np.arange(start, start + self.n_beam)

    @cached_property
    def groups(self) -> tuple[str, ...]:
        """Group of every DOF (one of :data:`DOF_GROUPS`)."""
        g = ["theta_A"] * 4 + ["theta_B"] * 2 + ["theta_C"]
        g += ["cabin"] * len(self.cabin)
        g += ["cable"] * (self.ne - 1) + ["beam"] * self.n_beam
        return tuple(g)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no DOF named {name!r}; DOFs are {self.names}") from None


class RollerBatteryModel:
    """The discretised model for one parameter set (caches mesh, basis, Jacobians).

    Parameters
    ----------
    params : ModelParameters
        Nondimensional parameters (defaults = the paper's).
    lumped_cable_mass : bool
        Lumped instead of consistent cable mass (for exploring readings).
    """

    def __init__(self, params: ModelParameters | None = None, *, lumped_cable_mass: bool = False) -> None:
        self.params = params if params is not None else ModelParameters()
        self.kin = BatteryKinematics(self.params)
        self.mesh: CableMesh = cable_mesh(self.params, lumped_mass=lumped_cable_mass)
        self.beam: BeamBasis = beam_basis(self.params.n_modes_beam, self.params.tip_mass_for_basis)
        self.point_masses = np.concatenate(
            [self.params.m_P, self.params.m_A, self.params.m_B, [self.params.m_t]]
        )
        self.layout = DofLayout(self.params.ne, self.params.n_modes_beam, with_cabin=False)
        self.layout_cabin = DofLayout(self.params.ne, self.params.n_modes_beam, with_cabin=True)

    # -- maps between generalised and battery coordinates ------------------
    def battery_map(self, layout: DofLayout) -> np.ndarray:
        """Matrix ``T`` with battery coordinates ``z = T q``, shape (8, n)."""
        T = np.zeros((8, layout.size))
        T[np.arange(7), layout.battery] = 1.0
        T[7, layout.beam] = self.beam.tip
        return T

    def cable_map(self, layout: DofLayout) -> np.ndarray:
        """Matrix ``S`` with the free cable nodal displacements ``X = S q``, shape (ne-1, n)."""
        S = np.zeros((self.params.ne - 1, layout.size))
        S[np.arange(self.params.ne - 1), layout.cable] = 1.0
        return S

    def contact_rows(self, layout: DofLayout) -> np.ndarray:
        """Rows selecting the cable displacement at the rollers, ``w_i = W q``, shape (8, n)."""
        S = self.cable_map(layout)
        return S[self.mesh.roller_nodes - 1]

    def point_jacobian(self, layout: DofLayout, q: np.ndarray | None = None) -> np.ndarray:
        """Jacobian of the 15 battery points w.r.t. the generalised coordinates, (15, 2, n)."""
        T = self.battery_map(layout)
        z = np.zeros(8) if q is None else T @ q
        return self.kin.jacobian(z) @ T

    # -- linear matrices about the reference configuration -----------------
    def structural_mass(self, layout: DofLayout, q: np.ndarray | None = None) -> np.ndarray:
        """Mass matrix of battery, cable and beam (no cabin), shape (n, n)."""
        J = self.point_jacobian(layout, q)
        M = np.einsum("p,pai,paj->ij", self.point_masses, J, J)
        c, b = layout.cable, layout.beam
        M[np.ix_(c, c)] += self.mesh.mass
        M[np.ix_(b, b)] += self.beam.mass
        return M

    def contact_gradient(self, layout: DofLayout) -> np.ndarray:
        """``g_i = d Delta L_i / d q`` at the reference, shape (8, n)."""
        J = self.point_jacobian(layout)
        return J[:8, 1, :] - self.contact_rows(layout)

    def structural_stiffness(self, layout: DofLayout) -> np.ndarray:
        """Stiffness of contact springs, cable and beam about the reference, (n, n)."""
        G = self.contact_gradient(layout)
        K = G.T @ (np.asarray(self.params.K_contact)[:, None] * G)
        c, b = layout.cable, layout.beam
        K[np.ix_(c, c)] += self.mesh.stiffness
        K[np.ix_(b, b)] += self.beam.stiffness
        return K

    @cached_property
    def M(self) -> np.ndarray:
        """Linear mass matrix without the cabin, (n, n)."""
        return self.structural_mass(self.layout)

    @cached_property
    def K(self) -> np.ndarray:
        """Linear stiffness matrix without the cabin, (n, n)."""
        return self.structural_stiffness(self.layout)

    @cached_property
    def _eig(self) -> tuple[np.ndarray, np.ndarray]:
        w2, V = sla.eigh(self.K, self.M)
        return w2, V

    @cached_property
    def C(self) -> np.ndarray:
        """Damping matrix without the cabin (see :meth:`damping_matrix`)."""
        return self.damping_matrix()

    def group_ratios(self) -> dict[str, float]:
        """Damping ratio of each DOF group (Section 5.2)."""
        p = self.params
        return {"theta_A": p.zeta_A, "theta_B": p.zeta_B, "theta_C": p.zeta_C,
                "cable": p.zeta_cable, "beam": p.zeta_beam}

    def energy_shares(self, shapes: np.ndarray, layout: DofLayout | None = None,
                      M: np.ndarray | None = None) -> np.ndarray:
        """Kinetic-energy share of each DOF group per mode, shape (n_modes, n_groups).

        ``E_g = phi_g^T M_gg phi_g`` (diagonal blocks of the mass matrix), normalised
        to sum 1 per mode; groups in :data:`DOF_GROUPS` order (the cabin column is 0
        without the cabin). The diagonal blocks keep every share >= 0; the coupling
        blocks are the remainder of the total kinetic energy and are not attributed.
        """
        layout = self.layout if layout is None else layout
        M = self.M if M is None else M
        shapes = np.atleast_2d(shapes)
        groups = np.array(layout.groups)
        out = np.zeros((shapes.shape[0], len(DOF_GROUPS)))
        for k, g in enumerate(DOF_GROUPS):
            idx = np.nonzero(groups == g)[0]
            if idx.size:
                Mg = M[np.ix_(idx, idx)]
                out[:, k] = np.einsum("mi,ij,mj->m", shapes[:, idx], Mg, shapes[:, idx])
        return out / out.sum(axis=1, keepdims=True)

    def damping_matrix(self) -> np.ndarray:
        """Classical damping realising the per-group ratios of Section 5.2 (no cabin).

        Construction: with the undamped modes ``Phi`` (mass-normalised,
        ``Phi^T M Phi = I``) and circular frequencies ``omega_r``, each mode gets
        the energy-weighted ratio ``zeta_r = sum_g e_rg zeta_g`` (``e_rg`` = its
        kinetic-energy share in group g, :meth:`energy_shares`), and
        ``C = M Phi diag(2 zeta_r omega_r) Phi^T M``. A mode confined to one
        group is damped exactly at that group's ratio; a mixed mode at the
        energy-weighted mean (the idea of the modal strain-energy method). The
        modes stay real, so identified and predicted shapes are comparable by MAC.
        A diagonal ``d_m`` per DOF (Eq. 16 literally) cannot realise prescribed
        modal ratios on these strongly coupled modes.
        """
        w2, V = self._eig
        shares = self.energy_shares(V.T)
        ratios = self.group_ratios()
        zeta = shares @ np.array([ratios.get(g, 0.0) for g in DOF_GROUPS])
        omega = np.sqrt(np.maximum(w2, 0.0))
        MV = self.M @ V
        return MV @ np.diag(2.0 * zeta * omega) @ MV.T

    def modal_damping_ratios(self) -> np.ndarray:
        """The ratios ``zeta_r`` that :meth:`damping_matrix` assigns, one per mode."""
        w2, V = self._eig
        shares = self.energy_shares(V.T)
        ratios = self.group_ratios()
        return shares @ np.array([ratios.get(g, 0.0) for g in DOF_GROUPS])

    # -- output points -------------------------------------------------------
    def normal_rows(self, layout: DofLayout) -> np.ndarray:
        """Linearised displacement along e2 of the 15 points, ``u . e2 = R q``, (15, n)."""
        return self.point_jacobian(layout)[:, 1, :]

    @staticmethod
    def point_names() -> tuple[str, ...]:
        return POINT_NAMES

    def vertical(self) -> np.ndarray:
        return vertical_in_local(self.params.phi_R)
