"""Logger orientation from the gravity it measures at rest.

Construction (sensor frame -> body frame)
-----------------------------------------
Body-frame components are ordered ``(normal, along, lateral)``: for the
battery ``normal = e2`` and ``along = e1`` (the battery frame, rotated by
phi_R from the global frame), for the tower ``e2^0, e1^0``, for the cabin
``b1, b2``.  ``lateral = normal x along`` so that the frame is right-handed and
the sensor->body matrix is a proper rotation (in the paper's notation this is
``-e3``; only its sign convention differs).

1. The manifest's nominal axes give the nominal rotation ``R0`` (rows: the
   sensor-frame unit vectors of the nominal normal, along and lateral axes).
2. At rest an accelerometer reads the specific force ``+g`` along the global
   *upward* vertical ``e2^0``.  Its mean over a rest window (or over the whole
   record when the logger is quasi-static) gives the gravity direction cosines
   ``g_i = a_i / |a|`` in the sensor frame: ``u``.
3. The body's upward vertical in body components is
   ``up = (cos phi, sin phi, 0)`` where ``phi`` is the body's nominal
   inclination relative to the global frame (phi_R for the battery: e2^0 =
   sin(phi_R) e1 + cos(phi_R) e2; 0 for the tower and a cabin at rest).
   Nominally the logger would measure ``v = R0^T up``.
4. The true rotation is ``R = R0 Q`` with ``Q`` the *smallest* rotation
   taking ``u`` to ``v`` (Rodrigues, about ``u x v``).  Then ``R u = up``
   exactly: the measured gravity fixes the tilt (two angles), and the nominal
   axes fix the sign and the rotation about gravity (which gravity cannot see).

``tilt_deg`` is the angle between the sensor axis nominally along the body
normal and the measured upward vertical (the paper's deviation of the sensor
axis from gravity; it includes phi for the battery).  ``misalignment_deg`` is
the angle of ``Q``: how far the logger sits from its nominal mounting once the
body's inclination is accounted for.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np

AXIS_VECTORS: dict[str, np.ndarray] = {
    "+x": np.array([1.0, 0.0, 0.0]), "-x": np.array([-1.0, 0.0, 0.0]),
    "+y": np.array([0.0, 1.0, 0.0]), "-y": np.array([0.0, -1.0, 0.0]),
    "+z": np.array([0.0, 0.0, 1.0]), "-z": np.array([0.0, 0.0, -1.0]),
}
COMPONENTS = ("normal", "along", "lateral")
STANDARD_GRAVITY = 9.80665


def nominal_rotation(axis_normal: str, axis_along: str) -> np.ndarray:
    """Nominal sensor->body rotation ``R0`` (3, 3): ``v_body = R0 @ v_sensor``.

    Rows are the sensor-frame unit vectors of the body's normal, along and
    lateral (= normal x along) directions.
    """
    try:
        n, a = AXIS_VECTORS[axis_normal], AXIS_VECTORS[axis_along]
    except KeyError as exc:
        raise ValueError(f"axis must be one of {tuple(AXIS_VECTORS)}, got {exc.args[0]!r}") from None
    if abs(n @ a) > 0:
        raise ValueError(f"axis_normal {axis_normal} and axis_along {axis_along} are not perpendicular")
    return np.vstack([n, a, np.cross(n, a)])


def body_up(inclination_deg: float = 0.0) -> np.ndarray:
    """Upward vertical ``e2^0`` in body components (normal, along, lateral) for a body inclined by ``inclination_deg``."""
    p = np.deg2rad(inclination_deg)
    return np.array([np.cos(p), np.sin(p), 0.0])


def rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Smallest rotation matrix ``Q`` (3, 3) with ``Q @ u/|u| = v/|v|``."""
    u = np.asarray(u, float) / np.linalg.norm(u)
    v = np.asarray(v, float) / np.linalg.norm(v)
    c = float(np.clip(u @ v, -1.0, 1.0))
    axis = np.cross(u, v)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # 180 degrees: any axis perpendicular to u
        perp = np.cross(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(u, [0.0, 1.0, 0.0])
        k = perp / np.linalg.norm(perp)
        return 2.0 * np.outer(k, k) - np.eye(3)
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


@dataclass(frozen=True)
class Orientation:
    """Orientation of one logger.

    Attributes
    ----------
    rotation : (3, 3) sensor->body rotation, ``v_body = rotation @ v_sensor``, body components (normal, along, lateral).
    nominal_rotation : (3, 3) from the manifest's nominal axes.
    gravity_cosines : (3,) direction cosines of the measured upward vertical in the sensor frame (x, y, z).
    gravity_m_s2 : magnitude of the mean acceleration used (~9.81 if truly at rest).
    tilt_deg : angle between the nominal-normal sensor axis and the measured vertical
        (NaN when nothing was measured: method ``"nominal"``, see ``note``).
    misalignment_deg : angle between the measured vertical and the nominally expected one (NaN likewise).
    inclination_deg : the body inclination used (phi_R for the battery).
    method : ``"mean"`` (whole record), ``"rest"`` (lowest-variance window), ``"window"`` (given) or ``"nominal"`` (no data).
    window : (start, stop) column indices of the samples used (stop exclusive).
    note : why the orientation is only nominal ("" when measured).
    """

    rotation: np.ndarray
    nominal_rotation: np.ndarray
    gravity_cosines: np.ndarray
    gravity_m_s2: float
    tilt_deg: float
    misalignment_deg: float
    inclination_deg: float
    method: str
    window: tuple[int, int]
    note: str = ""

    def __post_init__(self) -> None:
        R = np.asarray(self.rotation)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ValueError("rotation must be a proper 3x3 rotation matrix")
        if self.method not in ("mean", "rest", "window", "nominal"):
            raise ValueError(f"unknown method {self.method!r}")

    def to_body(self, v: np.ndarray) -> np.ndarray:
        """Rotate (3, n) sensor-frame vectors to the body frame."""
        return self.rotation @ np.asarray(v)

    def to_dict(self) -> dict:
        return {
            "rotation": np.asarray(self.rotation).tolist(),
            "gravity_cosines": np.asarray(self.gravity_cosines).tolist(),
            "gravity_m_s2": self.gravity_m_s2,
            "tilt_deg": self.tilt_deg,
            "misalignment_deg": self.misalignment_deg,
            "inclination_deg": self.inclination_deg,
            "method": self.method,
            "window": list(self.window),
            "note": self.note,
        }


def _magnitude(acc: np.ndarray) -> np.ndarray:
    """|a| (n,) of (3, n) vectors, NaN where a component is: the row sum in the order ``np.sum(acc**2, axis=0)``
    adds them (the same values), without its (3, n) temporary."""
    sq = acc[0] * acc[0]
    sq += acc[1] * acc[1]
    sq += acc[2] * acc[2]
    return np.sqrt(sq, out=sq)


def find_rest_window(acc: np.ndarray, sample_rate_hz: float, window_s: float = 2.0, *,
                     magnitude: np.ndarray | None = None) -> tuple[int, int]:
    """Window (start, stop) of ``window_s`` seconds where |a| varies least (at least 90 % valid samples).

    Parameters
    ----------
    acc : (3, n) m/s^2, NaN where missing.
    magnitude : (n,) m/s^2, optional
        ``|a|`` of ``acc`` when the caller has it already (NaN where missing).
    """
    n = acc.shape[1]
    w = max(1, int(round(window_s * sample_rate_hz)))
    if n <= w:
        return 0, n
    mag = _magnitude(acc) if magnitude is None else magnitude
    k = n // w
    m = mag[: k * w].reshape(k, w)
    ok = np.isfinite(m)
    cnt = ok.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        if cnt.min() == w:
            # every sample valid (the usual record): the masked sums below without their masks, the same values
            mean = m.sum(axis=1) / cnt
            d = m - mean[:, None]
            d *= d
            var = d.sum(axis=1) / cnt
        else:
            mz = np.where(ok, m, 0.0)
            mean = mz.sum(axis=1) / cnt
            var = (np.where(ok, (m - mean[:, None]) ** 2, 0.0)).sum(axis=1) / cnt
    var[cnt < 0.9 * w] = np.inf
    if not np.isfinite(var).any():
        return 0, n
    i = int(np.argmin(var))
    return i * w, (i + 1) * w


def estimate_orientation(
    acc: np.ndarray,
    axis_normal: str,
    axis_along: str,
    *,
    inclination_deg: float = 0.0,
    sample_rate_hz: float = 1000.0,
    rest: Union[str, tuple[int, int]] = "auto",
    quasi_static_m_s2: float = 0.3,
    window_s: float = 2.0,
) -> Orientation:
    """Orientation of a logger from its accelerometer record.

    Parameters
    ----------
    acc : (3, n) float, m/s^2 in the sensor frame, NaN where missing.
    axis_normal, axis_along : manifest nominal axes (``+x`` ... ``-z``).
    inclination_deg : nominal inclination of the body w.r.t. the global frame (phi_R for the battery, 0 otherwise).
    sample_rate_hz : for the rest-window length.
    rest : ``"auto"`` (whole-record mean if the std of |a| is below
        ``quasi_static_m_s2``, else the quietest ``window_s`` window), ``"mean"``,
        ``"rest"``, or an explicit (start, stop) column range.

    Returns
    -------
    Orientation
    """
    acc = np.asarray(acc, dtype=np.float64)
    if acc.ndim != 2 or acc.shape[0] != 3:
        raise ValueError(f"acc must be (3, n), got {acc.shape}")
    R0 = nominal_rotation(axis_normal, axis_along)
    up = body_up(inclination_deg)
    n = acc.shape[1]
    finite = np.isfinite(acc).all(axis=0)
    all_finite = bool(finite.all())
    if not finite.any():
        # no gravity measured: the nominal rotation is the best guess, but a tilt computed from
        # it would only restate the manifest and read as a measurement
        v = R0.T @ up
        return Orientation(R0, R0, v, float("nan"), float("nan"), float("nan"), float(inclination_deg), "nominal",
                           (0, 0), note=f"no valid sample in {n} columns: nominal rotation, tilt not measured")
    if isinstance(rest, tuple):
        a, b = max(0, int(rest[0])), min(n, int(rest[1]))
        if b <= a:
            raise ValueError(f"empty rest window {rest} for {n} samples")
        method = "window"
    elif rest in ("auto", "mean", "rest"):
        method = rest
        # |a| once, for the quasi-static test and the rest window (the record is 14 MB at 10 minutes)
        norm = _magnitude(acc) if rest != "mean" else None
        if rest == "auto" and norm is not None:
            method = "mean" if float(np.std(norm if all_finite else norm[finite])) < quasi_static_m_s2 else "rest"
        a, b = (0, n) if method == "mean" else find_rest_window(acc, sample_rate_hz, window_s, magnitude=norm)
    else:
        raise ValueError(f"rest must be 'auto', 'mean', 'rest' or (start, stop), got {rest!r}")
    if all_finite:
        # nanmean's sums without its copy and masks: the same values when nothing is missing
        mean = np.mean(acc[:, a:b], axis=1)
    else:
        mean = np.nanmean(acc[:, a:b], axis=1) if np.isfinite(acc[:, a:b]).any() else np.nanmean(acc, axis=1)
    mag = float(np.linalg.norm(mean))
    if not mag > 0:
        raise ValueError("mean acceleration is zero: cannot find gravity")
    u = mean / mag
    v = R0.T @ up
    Q = rotation_between(u, v)
    R = R0 @ Q
    tilt = float(np.degrees(np.arccos(np.clip(R0[0] @ u, -1.0, 1.0))))
    mis = float(np.degrees(np.arccos(np.clip(u @ v, -1.0, 1.0))))
    return Orientation(R, R0, u, mag, tilt, mis, float(inclination_deg), method, (a, b))
