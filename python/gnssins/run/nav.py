"""Strapdown navigation from Python: thin wrappers over the core's mechanization."""

from __future__ import annotations

import numpy as np

from gnssins import _core
from gnssins.errors import InputError
from gnssins.io.trajectory import Trajectory


def mechanize(imu: np.ndarray, initial: np.ndarray, backward: bool = False) -> Trajectory:
    """Free-inertial navigation over an IMU record.

    Parameters
    ----------
    imu : (n, 7) array
        ``[t (s), dtheta x y z (rad), dv x y z (m/s)]``, body frame FRD.
    initial : (10,) array
        ``[t, lat, lon (rad), h (m), vn, ve, vd (m/s), roll, pitch, heading (rad)]`` at
        the first IMU epoch, or at the last one when ``backward``.
    backward : bool
        Run backward in time from the last epoch.

    Returns
    -------
    Trajectory
        The state at every IMU epoch, in time order.
    """
    imu = np.ascontiguousarray(imu, dtype=float)
    if imu.ndim != 2:
        raise InputError(f"imu: expected a 2-D array, got {imu.ndim} dimension(s)")
    initial = np.ascontiguousarray(initial, dtype=float).ravel()
    return Trajectory(state=_core.mechanize(imu, initial, backward))
