"""A simulated IMU as a small logger writes it (``write_logger``): the sensor's own axes,
rates in g and deg/s, its tick counter in ms as the time column, and an RTKLIB time-tag
file (:mod:`gnssins.io.timetag`) that places the ticks in GPS time, as the real car's
and the hand-held walk's loggers do; with the ``[input]`` and ``[imu_text]`` keys that
read it back."""

from __future__ import annotations

import datetime as dt
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gnssins.io._util import atomic_file
from gnssins.io.gnss import gps_to_datetime
from gnssins.io.imu import mounting_matrix
from gnssins.io.timetag import HEADER_LEN, MAGIC, fit_ticks, read_timetag
from gnssins.units import DEG, STANDARD_GRAVITY


@dataclass(frozen=True)
class Logger:
    """How the logger records (defaults: the real car's logger of shared/data, measured
    by its tag: clock rate +1.3e-5, writes every 15 ms, a few ms of latency)."""

    #: The sensor's axes in the vehicle: roll, pitch, yaw (deg) of ``gnssins.io.imu
    #: .mounting_matrix``, as ``[imu_mounting] rpy_deg`` would undo them.
    rpy_deg: tuple[float, float, float] = (180.0, 0.0, -90.0)
    #: The sensor clock's rate error (its ms per true ms, minus 1).
    clock_rate: float = 1.3e-5
    #: Its tick at the first sample (ms).
    tick0_ms: int = 1_234_567
    #: The logger writes what has arrived every this many ms ...
    write_ms: float = 15.0
    #: ... each sample arriving this many ms after it was taken (uniform).
    latency_ms: tuple[float, float] = (4.0, 9.0)
    seed: int = 1


#: The ``[imu_text]`` table of a logger file.
LAYOUT = {
    "delimiter": ",",
    "time_column": 7,
    "time_scale_s": 0.001,
    "accel_columns": [1, 2, 3],
    "accel_unit": "g",
    "gyro_columns": [4, 5, 6],
    "gyro_unit": "deg_per_s",
}


def write_logger(
    path: str | Path, imu: np.ndarray, week: int, logger: Logger = Logger()
) -> tuple[Path, Path, float]:
    """Writes the IMU record ``imu`` (KF-GINS increments, vehicle axes FRD, GPS time of
    ``week``) as ``path`` and its tag ``path.tag``; returns both and the ``[imu_mounting]
    time_offset_s`` that puts the file's samples, timed by the fit of their ticks to the
    tag (as ``process`` reads them), back on ``imu``'s times: the mean latency and the
    tick rounding, which a real user must estimate."""
    p = Path(path)
    rng = np.random.default_rng(logger.seed)
    t = imu[:, 0]
    dt_s = np.diff(t, prepend=2 * t[0] - t[1])
    c_bs = mounting_matrix(logger.rpy_deg)
    # Vehicle-axis rates to sensor axes: x_b = c_bs x_s, so x_s = c_bs^T x_b.
    gyro = (imu[:, 1:4] / dt_s[:, None]) @ c_bs / DEG
    accel = (imu[:, 4:7] / dt_s[:, None]) @ c_bs / STANDARD_GRAVITY
    true_ms = (t - t[0]) * 1000.0
    tick = logger.tick0_ms + np.floor(true_ms * (1.0 + logger.clock_rate)).astype(np.int64)
    lines = [
        f"{a[0]:.6f},{a[1]:.6f},{a[2]:.6f},{g[0]:.5f},{g[1]:.5f},{g[2]:.5f},{k}"
        for a, g, k in zip(accel, gyro, tick, strict=True)
    ]
    ends = np.cumsum([len(s) + 1 for s in lines])
    # The log starts 50 ms before the first sample; samples arrive after their latency.
    lead_ms = 50.0
    arrive = lead_ms + true_ms + rng.uniform(*logger.latency_ms, t.size)
    recs = []
    for w in np.arange(0.0, arrive[-1] + logger.write_ms, logger.write_ms):
        k = int(np.searchsorted(arrive, w, side="right"))
        if k:
            recs.append((round(w), int(ends[k - 1])))
    start = gps_to_datetime(week, float(t[0]) - lead_ms / 1000.0)
    seconds = (start - dt.datetime(1970, 1, 1)).total_seconds()
    head = (MAGIC + b" demo5").ljust(HEADER_LEN - 4, b"\0") + struct.pack("<I", logger.tick0_ms)
    body = struct.pack("<Id", int(seconds), seconds - int(seconds))
    body += b"".join(struct.pack("<II", a, b) for a, b in recs)
    tag = p.with_name(p.name + ".tag")
    with atomic_file(p) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="ascii")
    with atomic_file(tag) as tmp:
        tmp.write_bytes(head + body)
    ticks = tick.astype(float)
    fit = fit_ticks(read_timetag(tag), p, np.arange(1, t.size + 1), ticks)
    return p, tag, -float(np.mean(fit(ticks) - t))
