"""Trajectory tables: the CSV of the interface contract (out, and reference in).

Header line, then one epoch per line::

    time_s,lat_deg,lon_deg,height_m,vn_mps,ve_mps,vd_mps,roll_deg,pitch_deg,heading_deg

optionally followed by standard-deviation columns ``sd_north_m, sd_east_m, sd_down_m,
sd_vn_mps, sd_ve_mps, sd_vd_mps, sd_roll_deg, sd_pitch_deg, sd_heading_deg``. Latitude
and longitude carry 11 decimals (1 um), angles 9 (2e-5 mgon).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gnssins.errors import FileFormatError
from gnssins.io._util import check_increasing, parse_numeric_rows, read_lines, write_csv
from gnssins.units import DEG

COLUMNS = (
    "time_s",
    "lat_deg",
    "lon_deg",
    "height_m",
    "vn_mps",
    "ve_mps",
    "vd_mps",
    "roll_deg",
    "pitch_deg",
    "heading_deg",
)
SD_COLUMNS = (
    "sd_north_m",
    "sd_east_m",
    "sd_down_m",
    "sd_vn_mps",
    "sd_ve_mps",
    "sd_vd_mps",
    "sd_roll_deg",
    "sd_pitch_deg",
    "sd_heading_deg",
)
_FMT = ["%.6f", "%.11f", "%.11f", "%.5f", "%.6f", "%.6f", "%.6f", "%.9f", "%.9f", "%.9f"]
_SD_FMT = ["%.5f"] * 6 + ["%.9f"] * 3


@dataclass(frozen=True)
class Trajectory:
    """Positions, velocities and attitudes at epochs, SI units.

    ``state`` is an (n, 10) array ``[t, lat, lon (rad), h (m), vn, ve, vd (m/s),
    roll, pitch, heading (rad)]`` — the core's layout; ``sd`` an optional (n, 9) array of
    standard deviations ``[north, east, down (m), vn, ve, vd (m/s), roll, pitch,
    heading (rad)]``.
    """

    state: np.ndarray
    sd: np.ndarray | None = None

    @property
    def time(self) -> np.ndarray:
        """GPS time (s)."""
        return self.state[:, 0]

    def __len__(self) -> int:
        return int(self.state.shape[0])


def to_file_units(state: np.ndarray) -> np.ndarray:
    """Converts a core state array (rad) into the file layout (deg)."""
    out = np.array(state, dtype=float, copy=True)
    out[:, [1, 2, 7, 8, 9]] /= DEG
    return out


def from_file_units(table: np.ndarray) -> np.ndarray:
    """Converts the file layout (deg) into a core state array (rad)."""
    out = np.array(table, dtype=float, copy=True)
    out[:, [1, 2, 7, 8, 9]] *= DEG
    return out


def write_trajectory_csv(path: str | os.PathLike[str], traj: Trajectory) -> None:
    """Writes the contract's trajectory CSV."""
    table = to_file_units(traj.state)
    names, fmt = list(COLUMNS), list(_FMT)
    if traj.sd is not None:
        sd = np.array(traj.sd, dtype=float, copy=True)
        sd[:, 6:9] /= DEG
        table = np.column_stack([table, sd])
        names += SD_COLUMNS
        fmt += _SD_FMT
    write_csv(path, table, fmt, ",".join(names))


def read_trajectory_csv(path: str | os.PathLike[str]) -> Trajectory:
    """Reads a trajectory CSV of the contract; columns are found by their header names."""
    p = Path(path)
    lines = read_lines(p)
    if not lines:
        raise FileFormatError(p, "empty file")
    names = [n.strip() for n in lines[0].split(",")]
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise FileFormatError(p, f"header lacks column(s) {', '.join(missing)}", 1)
    rows = [(i, s) for i, s in enumerate(lines[1:], start=2) if s.strip()]
    if not rows:
        raise FileFormatError(p, "no epochs")
    try:
        table = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
        fast = table.shape == (len(rows), len(names)) and bool(np.all(np.isfinite(table)))
    except ValueError:
        fast = False
    if not fast:  # locate the offending line
        table = parse_numeric_rows(p, rows, len(names), sep=",")
    check_increasing(p, table[:, names.index("time_s")], np.array([n for n, _ in rows]))
    state = from_file_units(table[:, [names.index(c) for c in COLUMNS]])
    sd = None
    if all(c in names for c in SD_COLUMNS):
        sd = table[:, [names.index(c) for c in SD_COLUMNS]]
        sd[:, 6:9] *= DEG
    return Trajectory(state=state, sd=sd)
