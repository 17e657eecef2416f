"""``gnssins compare TRAJ REFERENCE``: TRAJ minus REFERENCE in north, east, up (m),
velocity (m/s) and roll, pitch, heading (mgon), with statistics over the whole span and
per segment — the paper's Figs. 2-3 against a reference trajectory.

Either side may be a trajectory CSV of the contract, an SBET (with the smrmsg next to it
ignored) or a KF-GINS navigation result (``.nav``: week, seconds of week, lat, lon (deg),
height (m), vn, ve, vd (m/s), roll, pitch, yaw (deg)). By default the reference is
interpolated to TRAJ's epochs inside its span (linear; angles unwrapped first);
``exact`` keeps only the epochs both have (within 1 us).

Segments: with none given, the static start, the motion and the static end, found from
TRAJ's speed (below 0.05 m/s for at least 5 s); or user windows ``(name, start, end)``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gnssins.errors import FileFormatError
from gnssins.io._util import read_table
from gnssins.io.sbet import read_sbet
from gnssins.io.trajectory import Trajectory, read_trajectory_csv
from gnssins.run.deviation import state_deviation
from gnssins.units import DEG

#: Names of the compared components, in the order of :meth:`Comparison.deviations`.
NAMES = (
    "north_m",
    "east_m",
    "up_m",
    "horizontal_m",
    "vn_mps",
    "ve_mps",
    "vd_mps",
    "roll_mgon",
    "pitch_mgon",
    "heading_mgon",
)
STATIC_SPEED_MPS = 0.05
STATIC_MIN_S = 5.0


def read_any_trajectory(path: str | os.PathLike[str]) -> Trajectory:
    """A trajectory CSV, an SBET, a KF-GINS ``.nav`` file or the onboard EKF solution of
    a UMN flight-data MATLAB file, recognised by content."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such file")
    with open(p, "rb") as f:
        head = f.read(4096)
    if head.startswith(b"MATLAB"):
        from gnssins.io.umn import read_umn_mat

        return read_umn_mat(p).ekf
    if p.suffix.lower() == ".sbet" or (b"\0" in head and p.suffix.lower() != ".nav"):
        return read_sbet(p)
    first = head.split(b"\n", 1)[0].decode("utf-8", "replace")
    if "time_s" in first:
        return read_trajectory_csv(p)
    a, lines = read_table(p, columns=11)
    if np.any(np.abs(a[:, 2]) > 90):
        raise FileFormatError(p, "not a KF-GINS .nav file (latitude out of range)", int(lines[0]))
    st = np.column_stack([a[:, 1], a[:, 2:4] * DEG, a[:, 4], a[:, 5:8], a[:, 8:11] * DEG])
    return Trajectory(state=st)


def _interp(t: np.ndarray, ref: np.ndarray) -> np.ndarray:
    out = np.empty((t.size, 10))
    out[:, 0] = t
    for j in range(1, 10):
        y = ref[:, j]
        if j in (2, 7, 9):  # longitude, roll, heading wrap
            y = np.unwrap(y)
        out[:, j] = np.interp(t, ref[:, 0], y)
    return out


@dataclass(frozen=True)
class Comparison:
    """Deviations of a trajectory from a reference at common epochs."""

    time: np.ndarray
    #: (n, 10) in the order of :data:`NAMES`.
    deviations: np.ndarray
    segments: list[tuple[str, float, float]]

    def stats(self, mask: np.ndarray | None = None) -> dict[str, dict[str, float]]:
        """RMS, mean, max |.| and 95th percentile of |.| per component."""
        d = self.deviations if mask is None else self.deviations[mask]
        out = {}
        for j, name in enumerate(NAMES):
            v = d[:, j]
            out[name] = {
                "rms": float(np.sqrt(np.mean(v**2))),
                "mean": float(np.mean(v)),
                "max": float(np.max(np.abs(v))),
                "p95": float(np.percentile(np.abs(v), 95)),
            }
        return out

    def report(self) -> dict[str, dict[str, dict[str, float]]]:
        """The statistics over everything (``"all"``) and per segment."""
        out = {"all": self.stats()}
        for name, a, b in self.segments:
            m = (self.time >= a) & (self.time <= b)
            if np.any(m):
                out[name] = self.stats(m)
        return out


def compare(
    traj: Trajectory,
    reference: Trajectory,
    exact: bool = False,
    segments: list[tuple[str, float, float]] | None = None,
) -> Comparison:
    """TRAJ minus REFERENCE (see the module notes)."""
    s, r = traj.state, reference.state
    if exact:
        i = np.searchsorted(r[:, 0], s[:, 0])
        i = np.clip(i, 0, r.shape[0] - 1)
        j = np.clip(i - 1, 0, r.shape[0] - 1)
        near = np.where(np.abs(r[j, 0] - s[:, 0]) < np.abs(r[i, 0] - s[:, 0]), j, i)
        keep = np.abs(r[near, 0] - s[:, 0]) < 1e-6
        s, rr = s[keep], r[near[keep]]
    else:
        keep = (s[:, 0] >= r[0, 0]) & (s[:, 0] <= r[-1, 0])
        s = s[keep]
        rr = _interp(s[:, 0], r)
    if s.shape[0] == 0:
        raise ValueError("the trajectory and the reference have no epochs in common")
    d = state_deviation(s, rr)
    dev = np.column_stack([d[:, 0], d[:, 1], -d[:, 2], np.hypot(d[:, 0], d[:, 1]), d[:, 3:9]])
    if segments is None:
        segments = auto_segments(Trajectory(state=s))
    return Comparison(time=s[:, 0], deviations=dev, segments=segments)


def auto_segments(traj: Trajectory) -> list[tuple[str, float, float]]:
    """Static start, motion, static end from the speed (when there is a rest)."""
    t = traj.state[:, 0]
    moving = np.linalg.norm(traj.state[:, 4:7], axis=1) >= STATIC_SPEED_MPS
    if not np.any(moving):
        return [("static", float(t[0]), float(t[-1]))]
    first, last = int(np.argmax(moving)), int(moving.size - 1 - np.argmax(moving[::-1]))
    out = []
    if t[first] - t[0] >= STATIC_MIN_S:
        out.append(("static_start", float(t[0]), float(t[first])))
    out.append(("motion", float(t[first]), float(t[last])))
    if t[-1] - t[last] >= STATIC_MIN_S:
        out.append(("static_end", float(t[last]), float(t[-1])))
    return out


def figure(c: Comparison, title: str = "") -> Any:
    """Deviation time series like the paper's Figs. 2-3: north, east, up; roll, pitch,
    heading (a matplotlib figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = c.time - c.time[0]
    fig, axes = plt.subplots(2, 1, figsize=(11, 7), sharex=True)
    for j, name in ((0, "north"), (1, "east"), (2, "up")):
        axes[0].plot(t, c.deviations[:, j] * 100, lw=0.8, label=name)
    axes[0].set_ylabel("position deviation (cm)")
    for j, name in ((7, "roll"), (8, "pitch"), (9, "heading")):
        axes[1].plot(t, c.deviations[:, j], lw=0.8, label=name)
    axes[1].set_ylabel("attitude deviation (mgon)")
    axes[1].set_xlabel(f"time since {c.time[0]:.1f} s GPS (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    return fig


def plot(c: Comparison, path: str | os.PathLike[str], title: str = "") -> None:
    """Writes :func:`figure` as a PNG."""
    import matplotlib.pyplot as plt

    fig = figure(c, title)
    fig.savefig(path, dpi=120)
    plt.close(fig)


__all__ = ["Comparison", "auto_segments", "compare", "figure", "plot", "read_any_trajectory"]
