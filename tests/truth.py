"""A processed run against the simulator's exact truth, as the tuning tests score it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gnssins.io.trajectory import read_trajectory_csv
from gnssins.run.compare import Comparison, compare
from gnssins.units import MGON


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


def _compared(out: Path, truth_csv: Path) -> tuple[Comparison, np.ndarray]:
    """The run's final trajectory minus the truth, and its sigmas at the same epochs."""
    traj = read_trajectory_csv(out / "trajectory.csv")
    truth = read_trajectory_csv(truth_csv)
    c = compare(traj, truth)
    keep = (traj.time >= truth.time[0]) & (traj.time <= truth.time[-1])
    assert traj.sd is not None
    return c, traj.sd[keep]


def position_per_axis(out: Path, truth_csv: Path) -> tuple[np.ndarray, np.ndarray]:
    """RMS error (m) and rms(error / sigma) north, east, vertical of the run in ``out``."""
    c, sd = _compared(out, truth_csv)
    dev = c.deviations[:, 0:3]
    return np.sqrt(np.mean(dev**2, axis=0)), np.sqrt(np.mean((dev / sd[:, 0:3]) ** 2, axis=0))


def against_truth(out: Path, truth_csv: Path, skip_s: float = 0.0) -> dict[str, float]:
    """The final trajectory of the run in ``out`` against the truth, from ``skip_s`` after
    its first epoch: horizontal RMS (m), heading RMS (mgon), rms(error / sigma) of
    position, velocity and attitude."""
    c, sd_all = _compared(out, truth_csv)
    late = c.time >= c.time[0] + skip_s
    dev, sd = c.deviations[late], sd_all[late]
    st = c.stats(late)
    return {
        "horizontal_m": st["horizontal_m"]["rms"],
        "heading_mgon": st["heading_mgon"]["rms"],
        "position": rms(dev[:, 0:3] / sd[:, 0:3]),
        "velocity": rms(dev[:, 4:7] / sd[:, 3:6]),
        "attitude": rms(dev[:, 7:10] * MGON / sd[:, 6:9]),
    }
