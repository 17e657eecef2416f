"""SBET trajectories and smrmsg error files (Applanix), in and out.

SBET: 17 little-endian float64 per record, no header — time (GPS s), latitude, longitude
(rad), height (m), velocity x y z (m/s; north, east, down for wander angle 0), roll,
pitch, heading, wander angle (rad), body specific force x y z (m/s^2), body angular rate
x y z (rad/s). smrmsg: 10 float64 per record — time, sd north, east, down (m), sd vn, ve,
vd (m/s), sd roll, pitch, heading (arc minutes). gnssins writes both from the core while
the filter runs (``gnssins.run.process.run(..., sbet=, smrmsg=)``); these functions read them
(e.g. a vendor's SBET as a reference) and write them from arrays.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from gnssins.errors import FileFormatError
from gnssins.io._util import atomic_file, check_increasing
from gnssins.io.trajectory import Trajectory
from gnssins.units import DEG

SBET_FIELDS = 17
SMRMSG_FIELDS = 10
#: Radians per arc minute (smrmsg angle unit).
ARCMIN = DEG / 60.0
_DTYPE = np.dtype("<f8")


def _read_records(path: str | os.PathLike[str], width: int, what: str) -> np.ndarray:
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such file")
    size = p.stat().st_size
    rec = width * _DTYPE.itemsize
    if size == 0:
        raise FileFormatError(p, f"empty {what} file")
    if size % rec:
        raise FileFormatError(
            p,
            f"truncated {what} file: {size} bytes is not a whole number of {rec}-byte records "
            f"(record {size // rec + 1} is incomplete)",
        )
    a = np.fromfile(p, dtype=_DTYPE).reshape(-1, width).astype(float)
    bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
    if bad.size:
        raise FileFormatError(p, f"non-finite value in record {int(bad[0]) + 1}")
    check_increasing(p, a[:, 0])
    return a


def read_sbet_records(path: str | os.PathLike[str]) -> np.ndarray:
    """All records of an SBET file, (n, 17), as stored."""
    a = _read_records(path, SBET_FIELDS, "SBET")
    if np.any(np.abs(a[:, 1]) > np.pi / 2 + 1e-9) or np.any(np.abs(a[:, 2]) > 2 * np.pi + 1e-9):
        raise FileFormatError(path, "latitude/longitude out of range for radians: not an SBET file")
    return a


def read_smrmsg_records(path: str | os.PathLike[str]) -> np.ndarray:
    """All records of an smrmsg file, (n, 10), as stored (angles in arc minutes)."""
    a = _read_records(path, SMRMSG_FIELDS, "smrmsg")
    if np.any(a[:, 1:] < 0):
        raise FileFormatError(path, "negative standard deviation: not an smrmsg file")
    return a


def read_sbet(
    path: str | os.PathLike[str], smrmsg: str | os.PathLike[str] | None = None
) -> Trajectory:
    """An SBET file as a :class:`Trajectory` (wander angle applied to the velocity, the
    heading taken as the true heading); with ``smrmsg`` its sigmas are interpolated to
    the SBET epochs."""
    r = read_sbet_records(path)
    state = sbet_state(r)
    sd = None
    if smrmsg is not None:
        m = read_smrmsg_records(smrmsg)
        cols = [np.interp(r[:, 0], m[:, 0], m[:, j]) for j in range(1, SMRMSG_FIELDS)]
        sd = np.column_stack(cols)
        sd[:, 6:9] *= ARCMIN
    return Trajectory(state=state, sd=sd)


def sbet_state(r: np.ndarray) -> np.ndarray:
    """(n, 10) core states of (n, 17) SBET records (the wander angle applied to the
    velocity, the heading taken as the true heading)."""
    alpha = r[:, 10]
    ca, sa = np.cos(alpha), np.sin(alpha)
    # Wander frame x, y rotated by the wander angle from north, east.
    vn = ca * r[:, 4] - sa * r[:, 5]
    ve = sa * r[:, 4] + ca * r[:, 5]
    heading = r[:, 9].copy()
    out = np.abs(heading) > np.pi
    heading[out] = np.angle(np.exp(1j * heading[out]))
    return np.column_stack([r[:, 0:4], vn, ve, r[:, 6], r[:, 7], r[:, 8], heading])


def sbet_records(
    traj: Trajectory,
    specific_force_b: np.ndarray | None = None,
    angular_rate_b: np.ndarray | None = None,
) -> np.ndarray:
    """The (n, 17) SBET records of a trajectory (wander angle 0; body rates zero unless
    given as (n, 3) arrays)."""
    s = traj.state
    n = s.shape[0]
    zeros = np.zeros((n, 3))
    f = zeros if specific_force_b is None else specific_force_b
    w = zeros if angular_rate_b is None else angular_rate_b
    return np.column_stack([s[:, 0:10], np.zeros(n), f, w])


def write_sbet(path: str | os.PathLike[str], records: np.ndarray) -> None:
    """Writes (n, 17) SBET records (see :func:`sbet_records`)."""
    _write(path, records, SBET_FIELDS)


def smrmsg_records(traj: Trajectory) -> np.ndarray:
    """The (n, 10) smrmsg records of a trajectory with sigmas (angles to arc minutes)."""
    if traj.sd is None:
        raise ValueError("the trajectory has no standard deviations")
    sd = np.array(traj.sd, dtype=float)
    sd[:, 6:9] /= ARCMIN
    return np.column_stack([traj.time, sd])


def write_smrmsg(path: str | os.PathLike[str], records: np.ndarray) -> None:
    """Writes (n, 10) smrmsg records (see :func:`smrmsg_records`)."""
    _write(path, records, SMRMSG_FIELDS)


def _write(path: str | os.PathLike[str], records: np.ndarray, width: int) -> None:
    a = np.ascontiguousarray(records, dtype=_DTYPE)
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"expected an (n, {width}) array, got {a.shape}")
    with atomic_file(path) as tmp:
        a.tofile(tmp)
