"""Kinematics of the roller battery (paper Appendix A, Eqs 17-22).

All vectors are components in the battery frame ``(e1, e2)``, which is rotated
by ``phi_R`` from the global frame ``(e1^0, e2^0)`` (e2^0 vertical up).  The
rotations are absolute, exactly as Eqs 18-19 are written: ``theta_Bk`` is the
angle of balancer B_k with respect to e1 (not relative to the C beam), and
``theta_Aj`` the angle of roller pair A_j.

Points are ordered ``P1..P8, A1..A4, B1, B2, C`` (:data:`POINT_NAMES`).
"""

from __future__ import annotations

import numpy as np

from model.parameters import ModelParameters

__all__ = [
    "POINT_NAMES",
    "BATTERY_COORDS",
    "rotation_matrix",
    "cabin_rotation_matrix",
    "global_to_local",
    "vertical_in_local",
    "reference_positions",
    "BatteryKinematics",
]

POINT_NAMES: tuple[str, ...] = tuple(
    [f"P{i}" for i in range(1, 9)] + [f"A{j}" for j in range(1, 5)] + ["B1", "B2", "C"]
)
#: the battery's own coordinates, the columns of :meth:`BatteryKinematics.jacobian`
BATTERY_COORDS: tuple[str, ...] = (
    "theta_A1", "theta_A2", "theta_A3", "theta_A4", "theta_B1", "theta_B2", "theta_C", "v_tip",
)

# topology: parent of each stage and the sign c of its arm (Section 2.1.1)
_B_SIGN = np.array([1.0, -1.0])
_A_PARENT = np.array([0, 0, 1, 1])          # B index of A_j
_A_SIGN = np.array([1.0, -1.0, 1.0, -1.0])
_P_PARENT = np.repeat(np.arange(4), 2)      # A index of P_i
_P_SIGN = np.tile([1.0, -1.0], 4)


def rotation_matrix(angle: float) -> np.ndarray:
    """``[[cos, sin], [-sin, cos]]`` (Eqs 20-21: R_R, R_C, R_Bk, R_Aj)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, s], [-s, c]])


def cabin_rotation_matrix(theta_cab: float) -> np.ndarray:
    """``R_cab = [[sin, -cos], [cos, sin]]`` (Eq. 22)."""
    c, s = np.cos(theta_cab), np.sin(theta_cab)
    return np.array([[s, -c], [c, s]])


def global_to_local(phi_R: float) -> np.ndarray:
    """Matrix taking global components (e1^0, e2^0) to battery components (e1, e2).

    This is ``R_R`` of Eq. 20: e1 = cos(phi) e1^0 + sin(phi) e2^0 (counter-clockwise
    rotation by phi_R), so a global vector ``a`` has local components ``R_R a``.
    """
    return rotation_matrix(phi_R)


def vertical_in_local(phi_R: float) -> np.ndarray:
    """Components of the upward vertical e2^0 in the battery frame: ``(sin phi, cos phi)``."""
    return np.array([np.sin(phi_R), np.cos(phi_R)])


def reference_positions(params: ModelParameters) -> np.ndarray:
    """Reference positions of P1..P8, A1..A4, B1, B2, C, shape (15, 2), battery frame."""
    return BatteryKinematics(params).positions(np.zeros(8))


class BatteryKinematics:
    """Positions, Jacobian and velocity-quadratic accelerations of the 15 points.

    The battery coordinates ``z`` are ``(theta_A1..4, theta_B1, theta_B2,
    theta_C, v_tip)`` (:data:`BATTERY_COORDS`); ``v_tip`` moves C along the
    vertical (Eq. 17). Every point is C plus a chain of rigid arms
    ``a(theta) = (c d cos theta + h sin theta, c d sin theta - h cos theta)``
    (C -> B_k, B_k -> A_j, A_j -> P_i); all methods accept a batch of states
    (leading axes).
    """

    def __init__(self, params: ModelParameters) -> None:
        self.params = p = params
        # 14 arms: C->B1, C->B2, B->A1..A4, A->P1..P8
        self._cd = np.r_[_B_SIGN * p.d_C, _A_SIGN * p.d_B, _P_SIGN * p.d_A]
        self._h = np.r_[np.full(2, p.h_C), np.full(4, p.h_B), np.full(8, p.h_A)]
        self._angle = np.r_[np.full(2, 6), 4 + _A_PARENT, _P_PARENT]     # which coordinate turns each arm
        inc = np.zeros((15, 14))                                          # point p contains arm a
        for i in range(8):
            j = _P_PARENT[i]
            inc[i, [6 + i, 2 + j, _A_PARENT[j]]] = 1.0
        for j in range(4):
            inc[8 + j, [2 + j, _A_PARENT[j]]] = 1.0
        inc[12, 0] = inc[13, 1] = 1.0
        self._inc = inc
        sel = np.zeros((14, 8))
        sel[np.arange(14), self._angle] = 1.0
        self._inc_sel = inc[:, :, None] * sel[None, :, :]                 # (15, 14, 8)
        self._n = vertical_in_local(p.phi_R)

    def _arms(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ang = z[..., self._angle]
        c, s = np.cos(ang), np.sin(ang)
        cd, h = self._cd, self._h
        arm = np.stack([cd * c + h * s, cd * s - h * c], axis=-1)         # (..., 14, 2)
        arm_p = np.stack([-cd * s + h * c, cd * c + h * s], axis=-1)      # d arm / d theta
        return arm, arm_p

    def positions(self, z: np.ndarray) -> np.ndarray:
        """Positions ``r`` of the 15 points for battery coordinates ``z`` (..., 8), shape (..., 15, 2)."""
        z = np.asarray(z, dtype=float)
        arm, _ = self._arms(z)
        return self._inc @ arm + z[..., 7, None, None] * self._n

    def jacobian(self, z: np.ndarray) -> np.ndarray:
        """``d r / d z``, shape (..., 15, 2, 8)."""
        return self.evaluate(np.asarray(z, dtype=float), None)[1]

    def quadratic_acceleration(self, z: np.ndarray, zdot: np.ndarray) -> np.ndarray:
        """The part of the point accelerations not proportional to ``zddot``, shape (..., 15, 2).

        Each arm satisfies ``a'' = -a``, so ``d2/dt2 a = a' theta_dd - a theta_d^2``.
        """
        return self.evaluate(np.asarray(z, dtype=float), np.asarray(zdot, dtype=float))[2]

    def rotation_factors(self) -> tuple[np.ndarray, np.ndarray]:
        """Constant factors of the Jacobian's rotation columns, each shape (15, 2, 7).

        Column k < 7 of :meth:`jacobian` sums the derivatives ``a'(theta_k) =
        (-c d sin + h cos, c d cos + h sin)`` of the arms that coordinate k
        turns, so ``J[:, :, :7] = Jc * cos(z[:7]) + Js * sin(z[:7])`` (column 7,
        ``v_tip``, is the constant vertical). As every arm is ``a = (a'_y, -a'_x)``
        the rest of :meth:`evaluate` follows from those columns too::

            r[p] = (sum_k J[p, 1, k], -sum_k J[p, 0, k]) + v_tip n
            gam[p] = (-J[p, 1, :7] @ zdot[:7]**2, J[p, 0, :7] @ zdot[:7]**2)

        which lets a single state be evaluated with a few small products
        (:class:`model.transit.TransitSimulator` does, ~9000 times per transit).

        Returns
        -------
        Jc, Js : ndarray, shape (15, 2, 7)
        """
        sel = self._inc_sel[:, :, :7]                                     # (15, 14, 7): point, arm, angle
        h = np.einsum("pak,a->pk", sel, self._h)
        cd = np.einsum("pak,a->pk", sel, self._cd)
        return np.stack([h, cd], axis=1), np.stack([-cd, h], axis=1)

    def evaluate(self, z: np.ndarray, zdot: np.ndarray | None):
        """Positions (..., 15, 2), Jacobian (..., 15, 2, 8) and quadratic accelerations (..., 15, 2).

        The last is None when ``zdot`` is None.
        """
        arm, arm_p = self._arms(z)
        r = self._inc @ arm + z[..., 7, None, None] * self._n
        J = np.einsum("pak,...ax->...pxk", self._inc_sel, arm_p)
        J[..., 7] = self._n
        gam = None
        if zdot is not None:
            w2 = zdot[..., self._angle] ** 2
            gam = -(self._inc @ (arm * w2[..., None]))
        return r, J, gam
