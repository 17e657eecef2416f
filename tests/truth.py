"""A processed run against the simulator's exact truth, as the tuning tests score it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gnssins.io.trajectory import read_trajectory_csv
from gnssins.run.compare import compare
from gnssins.units import MGON


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


def against_truth(out: Path, truth_csv: Path, skip_s: float = 0.0) -> dict[str, float]:
    """The final trajectory of the run in ``out`` against the truth, from ``skip_s`` after
    its first epoch: horizontal RMS (m), heading RMS (mgon), rms(error / sigma) of
    position, velocity and attitude."""
    traj = read_trajectory_csv(out / "trajectory.csv")
    truth = read_trajectory_csv(truth_csv)
    c = compare(traj, truth)
    keep = (traj.time >= truth.time[0]) & (traj.time <= truth.time[-1])
    assert traj.sd is not None
    late = c.time >= c.time[0] + skip_s
    dev, sd = c.deviations[late], traj.sd[keep][late]
    st = c.stats(late)
    return {
        "horizontal_m": st["horizontal_m"]["rms"],
        "heading_mgon": st["heading_mgon"]["rms"],
        "position": rms(dev[:, 0:3] / sd[:, 0:3]),
        "velocity": rms(dev[:, 4:7] / sd[:, 3:6]),
        "attitude": rms(dev[:, 7:10] * MGON / sd[:, 6:9]),
    }
