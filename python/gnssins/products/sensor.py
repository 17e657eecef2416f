"""The solution at a sensor (camera, laser scanner): interpolated to event times from the
full-rate trajectory and carried from the IMU centre to the sensor by its lever arm and
boresight (docs/algorithms.md, "Products at a sensor").

Frames (DESIGN.md, "Sensors"): body b forward-right-down; sensor s with
``x_b = R(boresight) x_s``; navigation frame n north-east-down. Interpolation between two
epochs k, k+1 of the trajectory:

* position: cubic Hermite in latitude, longitude and height, the end slopes from the NED
  velocity (``dlat/dt = vn / (M + h)``, ``dlon/dt = ve / ((N + h) cos lat)``,
  ``dh/dt = -vd``);
* attitude: a cubic on the rotation group, ``C(u) = C_k Exp(rho(u))`` with ``rho`` the
  cubic Hermite in the tangent space at ``C_k`` from ``rho(0) = 0`` to
  ``rho(1) = Log(C_k^T C_k+1)``, its end slopes the body rates of central differences of
  the attitudes themselves (the second mapped through the inverse right Jacobian);
* velocity and standard deviations: linear.

A gap (an interval longer than ``GAP_FACTOR`` times the median step) and anything outside
the trajectory is refused: nothing is extrapolated.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from gnssins import _core
from gnssins.errors import InputError
from gnssins.io.trajectory import Trajectory
from gnssins.units import DEG

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation

#: An interval longer than this many median steps of the trajectory is a gap.
GAP_FACTOR = 5.0
#: Camera axes in the sensor frame s (columns: x_cam, y_cam, z_cam in s), DESIGN.md.
CAMERA_AXES: dict[str, np.ndarray] = {
    # x right, y forward (image up), z up: the camera looks along -z.
    "photogrammetric": np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]),
    # x right, y back (image down), z the viewing direction.
    "opencv": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
}


def rotation(euler: np.ndarray) -> Rotation:
    """Body-to-NED rotations of (m, 3) roll, pitch, heading (rad): ``Rz(h) Ry(p) Rx(r)``."""
    from scipy.spatial.transform import Rotation

    e = np.atleast_2d(np.asarray(euler, dtype=float))
    return Rotation.from_euler("ZYX", e[:, ::-1])


def euler_of(c: np.ndarray) -> np.ndarray:
    """(m, 3) roll, pitch, heading (rad, heading in [0, 2 pi)) of (m, 3, 3) body-to-NED
    matrices (the inverse of :func:`rotation`)."""
    from scipy.spatial.transform import Rotation

    e = Rotation.from_matrix(c).as_euler("ZYX")[:, ::-1].copy()
    e[:, 2] = np.mod(e[:, 2], 2 * np.pi)
    return e


def boresight_matrix(rpy_deg: Sequence[float]) -> np.ndarray:
    """``R(boresight)``: sensor axes to body axes, from roll, pitch, yaw (ZYX, deg)."""
    return rotation(np.asarray(rpy_deg, dtype=float) * DEG).as_matrix()[0]


def _refuse(names: Sequence[str], i: int, t: float, why: str) -> InputError:
    return InputError(f"event {names[i]} at {t:.6f} s: {why}")


def _segments(
    tk: np.ndarray, t: np.ndarray, step_s: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each of ``t``: the epoch of ``tk`` that starts its interval, the interval's
    length, and whether it is a gap (longer than :data:`GAP_FACTOR` median intervals, or
    steps of ``step_s`` when ``tk`` are only some epochs of a trajectory)."""
    k = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
    dt = tk[k + 1] - tk[k]
    step = float(np.median(np.diff(tk))) if step_s is None else step_s
    return k, dt, dt > GAP_FACTOR * step


def in_gap(tk: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Whether each of ``t`` falls in a gap of the epochs ``tk`` (no solution to
    interpolate there)."""
    return _segments(tk, t)[2]


def interpolate(
    traj: Trajectory,
    times: np.ndarray,
    names: Sequence[str] | None = None,
    step_s: float | None = None,
) -> Trajectory:
    """The trajectory at ``times`` (GPS s), with its sigmas when it has them; refuses a
    time outside it or in a gap, naming the event (``names[i]``, default its number
    from 1). ``traj`` may hold only the epochs around the times (each interval with one
    more epoch on either side, the first and the last epoch) when ``step_s`` gives the
    whole trajectory's median step."""
    t = np.asarray(times, dtype=float)
    label = list(names) if names is not None else [str(i + 1) for i in range(t.size)]
    s = traj.state
    tk = s[:, 0]
    if tk.size < 2:
        raise InputError("the trajectory has fewer than two epochs")
    for i in np.flatnonzero(~np.isfinite(t) | (t < tk[0]) | (t > tk[-1])):
        raise _refuse(
            label, int(i), float(t[i]), f"outside the trajectory {tk[0]:.3f}-{tk[-1]:.3f} s"
        )
    k, dt, gap = _segments(tk, t, step_s)
    for i in np.flatnonzero(gap):
        raise _refuse(
            label,
            int(i),
            float(t[i]),
            f"in a gap of the trajectory ({tk[k[i]]:.3f}-{tk[k[i] + 1]:.3f} s)",
        )
    u = (t - tk[k]) / dt
    out = np.empty((t.size, 10))
    out[:, 0] = t
    out[:, 1:4] = _hermite_position(s, k, u, dt)
    out[:, 4:7] = (1 - u)[:, None] * s[k, 4:7] + u[:, None] * s[k + 1, 4:7]
    out[:, 7:10] = _attitude(s, k, u)
    sd = None
    if traj.sd is not None:
        sd = (1 - u)[:, None] * traj.sd[k] + u[:, None] * traj.sd[k + 1]
    return Trajectory(state=out, sd=sd)


def _rates(s: np.ndarray) -> np.ndarray:
    """(n, 3) latitude, longitude, height rates of core states."""
    m, n = _core.radii(np.ascontiguousarray(s[:, 1]))
    h = s[:, 3]
    return np.column_stack([s[:, 4] / (m + h), s[:, 5] / ((n + h) * np.cos(s[:, 1])), -s[:, 6]])


def _hermite_position(s: np.ndarray, k: np.ndarray, u: np.ndarray, dt: np.ndarray) -> np.ndarray:
    p0, p1 = s[k, 1:4], s[k + 1, 1:4].copy()
    # Longitude across the antimeridian: continue from p0.
    p1[:, 1] = p0[:, 1] + np.angle(np.exp(1j * (p1[:, 1] - p0[:, 1])))
    d0, d1 = _rates(s[k]) * dt[:, None], _rates(s[k + 1]) * dt[:, None]
    u2, u3 = u * u, u * u * u
    h00, h10, h01, h11 = 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2
    p = h00[:, None] * p0 + h10[:, None] * d0 + h01[:, None] * p1 + h11[:, None] * d1
    p[:, 1] = np.angle(np.exp(1j * p[:, 1]))
    return p


def _attitude(s: np.ndarray, k: np.ndarray, u: np.ndarray) -> np.ndarray:
    n = s.shape[0]
    t = s[:, 0]

    def body_rate(j: np.ndarray) -> np.ndarray:
        # Central difference of the attitudes around epoch j (one-sided at the ends), rad/s.
        a, b = np.maximum(j - 1, 0), np.minimum(j + 1, n - 1)
        rel = rotation(s[a, 7:10]).inv() * rotation(s[b, 7:10])
        return rel.as_rotvec() / (t[b] - t[a])[:, None]

    dt = (t[k + 1] - t[k])[:, None]
    c0 = rotation(s[k, 7:10])
    theta = (c0.inv() * rotation(s[k + 1, 7:10])).as_rotvec()
    d0 = body_rate(k) * dt
    w1 = body_rate(k + 1) * dt
    d1 = w1 + 0.5 * np.cross(theta, w1)
    u2, u3 = u * u, u * u * u
    h10, h01, h11 = u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2
    rho = h10[:, None] * d0 + h01[:, None] * theta + h11[:, None] * d1
    from scipy.spatial.transform import Rotation

    return euler_of((c0 * Rotation.from_rotvec(rho)).as_matrix())


@dataclass(frozen=True)
class SensorPoses:
    """The sensor at m epochs (SI units)."""

    #: (m,) GPS time (s).
    time: np.ndarray
    #: (m, 3) latitude, longitude (rad), ellipsoidal height (m) of the sensor's origin.
    position: np.ndarray
    #: (m, 3, 3) sensor axes to NED.
    c_ns: np.ndarray
    #: (m, 3) roll, pitch, heading of the sensor frame (rad).
    euler: np.ndarray
    #: (m, 3) sd north, east, down of the sensor's position (m): the IMU's and the lever
    #: arm turned by the attitude's sd; None without sigmas.
    sd_ned: np.ndarray | None
    #: (m, 3) roll, pitch, heading of the body and their sd (rad), for propagation.
    body_euler: np.ndarray
    body_sd_euler: np.ndarray | None

    #: (m, 3, 3) the turn from the NED frame at the IMU to the one at the sensor, and
    #: (3, 3) the boresight (sensor axes to body): ``c_ns = turn c_nb c_bs``.
    turn: np.ndarray
    c_bs: np.ndarray

    def attitude_sd(
        self, left: np.ndarray | None = None, right: np.ndarray | None = None, angles: str = "rph"
    ) -> np.ndarray | None:
        """(m, 3) sd (rad) of the angles (``"rph"`` roll, pitch, heading; ``"opk"`` omega,
        phi, kappa) of ``left c_ns right`` (``left`` (m, 3, 3) or (3, 3), ``right`` (3, 3);
        default identities) from the body's attitude sd (independent), or None without
        sigmas: by the core's analytic derivatives (``gnssins_core::geometry``)."""
        if self.body_sd_euler is None:
            return None
        m = self.time.size
        lt = self.turn if left is None else np.asarray(left) @ self.turn
        rt = self.c_bs if right is None else self.c_bs @ np.asarray(right)
        return _core.attitude_sd(
            np.ascontiguousarray(np.broadcast_to(lt, (m, 3, 3)).reshape(m, 9)),
            np.ascontiguousarray(self.body_euler),
            np.ascontiguousarray(self.body_sd_euler),
            rt.tolist(),
            angles,
        )


def at_sensor(
    traj: Trajectory, lever_arm_m: Sequence[float], boresight_deg: Sequence[float]
) -> SensorPoses:
    """The sensor at the epochs of ``traj`` (e.g. from :func:`interpolate`): position
    ``r + C_nb l`` (l: IMU centre to sensor, body axes) and attitude ``C_ns = C_nb R`` (in
    the NED frame at the sensor), with the sigmas."""
    s = traj.state
    lever = np.asarray(lever_arm_m, dtype=float)
    # Position and attitude (relative to the NED frame at the sensor) by the core's
    # per-record transformation, the one of a scanner's SBET (gnssins_core::sensor).
    records = np.zeros((s.shape[0], 17))
    records[:, 0:10] = s
    bs = [x * DEG for x in boresight_deg]
    at = _core.sbet_at_sensor(records, lever.tolist(), bs)
    pos, euler = at[:, 1:4], at[:, 7:10]
    c_ns = rotation(euler).as_matrix()
    c_nb = rotation(s[:, 7:10]).as_matrix()
    c_bs = boresight_matrix(boresight_deg)
    # c_ns = turn c_nb c_bs: the turn between the two local-level frames (orthonormal).
    turn = c_ns @ c_bs.T @ np.transpose(c_nb, (0, 2, 1))
    sd_ned = None
    sd_euler = None if traj.sd is None else traj.sd[:, 6:9]
    if traj.sd is not None:
        sd_ned = _core.point_position_sd(
            np.ascontiguousarray(s[:, 7:10]),
            np.ascontiguousarray(traj.sd[:, 0:3]),
            np.ascontiguousarray(traj.sd[:, 6:9]),
            lever.tolist(),
        )
    return SensorPoses(
        time=s[:, 0].copy(),
        position=pos,
        c_ns=c_ns,
        euler=euler,
        sd_ned=sd_ned,
        body_euler=s[:, 7:10].copy(),
        body_sd_euler=sd_euler,
        turn=turn,
        c_bs=c_bs,
    )
