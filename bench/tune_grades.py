"""The README's table "tuned against the true model" (not part of `make bench`: about
8 min): for each IMU grade a simulated 20 min flight with that grade's errors; the config
of `gnssins init --profile GRADE` with the gyro white noise 3x too large, the
accelerometer's 3x too small and the Gauss-Markov variances 9x off (gyro up,
accelerometer down); then `tune`. Printed per grade, against the exact truth after 250 s:
horizontal position RMS, heading RMS and rms(error / sigma) of position, velocity and
attitude, for the true model, the wrong config and the tuned one.

    python bench/tune_grades.py [navigation tactical mems]
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from gnssins.commands.init import write_template
from gnssins.config import IMU_PROFILES
from gnssins.io.trajectory import read_trajectory_csv
from gnssins.run.compare import compare
from gnssins.sim import SimConfig, profile_errors, simulate, write_simulation
from gnssins.tuning.tune import tune, write_tuned
from gnssins.units import MGON

RATES_HZ = {"navigation": 200.0, "tactical": 200.0, "mems": 100.0}
SKIP_S = 250.0


def score(config: Path, truth_csv: Path, out: Path) -> str:
    r = subprocess.run(
        [sys.executable, "-m", "gnssins", "process", str(config), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
    )
    if r.returncode not in (0, 3):
        return f"failed: {r.stderr.strip()}"
    traj = read_trajectory_csv(out / "trajectory.csv")
    truth = read_trajectory_csv(truth_csv)
    c = compare(traj, truth)
    keep = (traj.time >= truth.time[0]) & (traj.time <= truth.time[-1])
    assert traj.sd is not None
    late = c.time > c.time[0] + SKIP_S
    dev, sd = c.deviations[late], traj.sd[keep][late]

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x**2)))

    st = c.stats(late)
    ratios = (
        rms(dev[:, 0:3] / sd[:, 0:3]),
        rms(dev[:, 4:7] / sd[:, 3:6]),
        rms(dev[:, 7:10] * MGON / sd[:, 6:9]),
    )
    return (
        f"{st['horizontal_m']['rms'] * 1000:.1f} mm, {st['heading_mgon']['rms']:.2f} mgon; "
        + " / ".join(f"{x:.2f}" for x in ratios)
    )


def wrong_config(d: Path, grade: str) -> Path:
    write_template(d / "init.toml", grade, str(d / "imu.npz"), str(d / "gnss.pos"))
    text = (d / "init.toml").read_text()
    i = IMU_PROFILES[grade]
    for key, value in (
        ("antenna_m", "[0.3, -0.1, -1.2]"),
        ("gyro_arw_deg_per_sqrt_h", f"{i.gyro_arw_deg_per_sqrt_h * 3:.6g}"),
        ("accel_vrw_mps_per_sqrt_h", f"{i.accel_vrw_mps_per_sqrt_h / 3:.6g}"),
        ("gyro_gm_sigma2_rad2_per_s2", f"{i.gyro_gm_sigma2_rad2_per_s2 * 9:.6g}"),
        ("accel_gm_sigma2_m2_per_s4", f"{i.accel_gm_sigma2_m2_per_s4 / 9:.6g}"),
    ):
        text = re.sub(rf"(?m)^{key} = [^#\n]*", f"{key} = {value}  ", text)
    (d / "wrong.toml").write_text(text)
    return d / "wrong.toml"


def main(grades: list[str]) -> None:
    for grade in grades:
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            sim = simulate(
                SimConfig(
                    duration_s=1200.0,
                    rest_s=120.0,
                    imu_rate_hz=RATES_HZ[grade],
                    seed=7,
                    **profile_errors(grade),
                )
            )
            write_simulation(sim, d, imu_format="npz", truth_rate_hz=10.0)
            wrong = wrong_config(d, grade)
            result = tune(wrong, workers=2)
            write_tuned(result, wrong, d / "tuned.toml")
            print(f"{grade} ({RATES_HZ[grade]:g} Hz), tuned in {result.seconds:.0f} s")
            for name, cfg in (
                ("true model", d / "process.toml"),
                ("init profile, noise wrong", wrong),
                ("tuned", d / "tuned.toml"),
            ):
                print(f"  {name}: {score(cfg, d / 'truth.csv', d / name.replace(' ', '_'))}")
            sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1:] or list(RATES_HZ))
