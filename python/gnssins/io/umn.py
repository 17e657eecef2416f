"""The University of Minnesota UAV flight-data MATLAB files (``insgnss_tools``): struct
``flight_data`` with one row per IMU sample (50 Hz) — ``time`` (s, the flight
computer's), gyro ``p q r`` (rad/s) and accelerometer ``ax ay az`` (m/s^2) in the body
frame (x forward, y right, z down), the GPS fix ``lat lon`` (deg), ``alt`` (m), ``vn ve
vd`` (m/s) and ``GPS_TOW`` (s), held between fixes (about 1 Hz), and the onboard EKF's
``navlat navlon`` (rad), ``navalt``, ``navvn navve navvd``, ``phi theta psi`` (rad).
Read with scipy.

GPS epochs are the samples where ``GPS_TOW`` changes; at those the flight computer's
clock is fitted to GPS time (a straight line; the fix arrives some hundreds of ms after its
time of validity, so the line carries that latency, which ``[imu_mounting] time_offset_s``
corrects). The file has no GPS sigmas: ``sd_neu_m`` is given by the caller.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gnssins.errors import FileFormatError
from gnssins.io.gnss import GnssPositions
from gnssins.io.trajectory import Trajectory
from gnssins.units import DEG

_IMU_FIELDS = ("time", "p", "q", "r", "ax", "ay", "az")
_GPS_FIELDS = ("lat", "lon", "alt", "vn", "ve", "vd", "GPS_TOW")
_NAV_FIELDS = ("navlat", "navlon", "navalt", "navvn", "navve", "navvd", "phi", "theta", "psi")


@dataclass(frozen=True)
class UmnFlight:
    """A flight: IMU increments in GPS time, the GPS fixes, the onboard EKF solution."""

    #: (n, 7): GPS seconds of week, gyro and accelerometer increments (rad, m/s), FRD.
    imu: np.ndarray
    gnss: GnssPositions
    #: The onboard EKF as a trajectory (where it is valid).
    ekf: Trajectory
    #: GPS seconds of week = c0 + c1 * flight-computer time.
    clock: tuple[float, float]
    #: RMS and max |residual| of the fix epochs about the clock line (s).
    clock_rms_s: float
    clock_max_s: float


def _struct(path: Path) -> Any:
    import scipy.io

    try:
        m = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except FileNotFoundError:
        raise FileFormatError(path, "no such file") from None
    except (ValueError, TypeError, OSError) as e:
        raise FileFormatError(path, f"not a MATLAB file scipy can read ({e})") from None
    fd = m.get("flight_data")
    if fd is None or not hasattr(fd, "_fieldnames"):
        raise FileFormatError(path, "no struct 'flight_data' (a UMN flight-data file)")
    missing = [f for f in _IMU_FIELDS + _GPS_FIELDS + _NAV_FIELDS if f not in fd._fieldnames]
    if missing:
        raise FileFormatError(path, f"flight_data lacks {', '.join(missing)}")
    return fd


def read_umn_mat(
    path: str | os.PathLike[str],
    sd_neu_m: tuple[float, float, float] = (2.5, 2.5, 5.0),
    vel_sd_neu_mps: tuple[float, float, float] = (0.2, 0.2, 0.4),
) -> UmnFlight:
    """Reads a UMN flight-data file (module notes); the file has no sigmas: ``sd_neu_m``
    for the positions, ``vel_sd_neu_mps`` for the velocities."""
    p = Path(path)
    fd = _struct(p)
    col = {f: np.asarray(getattr(fd, f), dtype=float).ravel() for f in _IMU_FIELDS + _GPS_FIELDS}
    n = col["time"].size
    if any(v.size != n for v in col.values()) or n < 10:
        raise FileFormatError(p, "flight_data fields differ in length or hold fewer than 10 rows")
    t, tow = col["time"], col["GPS_TOW"]
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(~np.isfinite(t[1:]) | (np.diff(t) <= 0))[0]) + 1
        raise FileFormatError(p, f"flight_data.time does not increase at row {k + 1}")
    fix = np.flatnonzero(np.diff(tow) != 0) + 1
    fix = fix[(tow[fix] > 0) & np.isfinite(tow[fix])]
    if fix.size < 10:
        raise FileFormatError(p, f"only {fix.size} GPS fixes (GPS_TOW changes)")
    a = np.column_stack([np.ones(fix.size), t[fix] - t[fix[0]]])
    (c0, c1), *_ = np.linalg.lstsq(a, tow[fix], rcond=None)
    resid = tow[fix] - a @ [c0, c1]
    c0 -= c1 * t[fix[0]]
    gps_t = c0 + c1 * t
    # IMU rows: from the second (the first has no interval), rates times the interval.
    dt = np.diff(gps_t)
    rates = np.column_stack([col[f] for f in ("p", "q", "r", "ax", "ay", "az")])[1:]
    if not np.all(np.isfinite(rates)):
        k = int(np.flatnonzero(~np.all(np.isfinite(rates), axis=1))[0]) + 2
        raise FileFormatError(p, f"flight_data: a non-finite IMU value in row {k}")
    imu = np.column_stack([gps_t[1:], rates * dt[:, None]])
    sd = np.tile(np.asarray(sd_neu_m, dtype=float), (fix.size, 1))
    gnss = GnssPositions(
        time_s=tow[fix],
        lat_rad=col["lat"][fix] * DEG,
        lon_rad=col["lon"][fix] * DEG,
        height_m=col["alt"][fix],
        sd_neu_m=sd,
        vel_neu_mps=np.column_stack([col["vn"][fix], col["ve"][fix], -col["vd"][fix]]),
        vel_sd_neu_mps=np.tile(np.asarray(vel_sd_neu_mps, dtype=float), (fix.size, 1)),
        sd_from_file=False,
    )
    nav = {f: np.asarray(getattr(fd, f), dtype=float).ravel() for f in _NAV_FIELDS}
    ok = (nav["navlat"] != 0) & np.all(np.isfinite(np.column_stack(list(nav.values()))), axis=1)
    ekf = Trajectory(
        state=np.column_stack(
            [gps_t[ok]]
            + [nav[f][ok] for f in ("navlat", "navlon", "navalt", "navvn", "navve", "navvd")]
            + [nav[f][ok] for f in ("phi", "theta")]
            + [np.mod(nav["psi"][ok], 2 * np.pi)]
        )
    )
    return UmnFlight(
        imu=imu,
        gnss=gnss,
        ekf=ekf,
        clock=(float(c0), float(c1)),
        clock_rms_s=float(np.sqrt(np.mean(resid**2))),
        clock_max_s=float(np.max(np.abs(resid))),
    )


__all__ = ["UmnFlight", "read_umn_mat"]
