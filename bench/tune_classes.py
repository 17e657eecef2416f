"""The acceptance matrix of `tune` per motion class (not part of `make bench`: about 5 min):
for each simulated class its record as a logger writes it (`simulate --vehicle NAME
--imu-format logger`: the sensor mounted 180/0/-90 deg, g and deg/s, a ms tick with an
RTKLIB tag; the helicopter's navigation-grade IMU as its own time-stamped increments,
`--imu-format text`: a logger's ms tick and tag leave timing errors of a fraction of a
ms, which at navigation grade are several attitude sigmas the filter does not model, its
true model's attitude rms(error/sigma) 3.7 instead of 1), the config of `gnssins init
--profile GRADE` with the white noise 3x off (gyro 3x too large, accelerometer 3x too
small), the layout, the tag and "estimate" for the mounting and the time offset; then
`tune` and `process`. Printed per class for the
tuned config and the true model: GNSS used in both passes, forward against reverse
(largest rms(separation / sigma)), horizontal and heading RMS against the exact truth
and rms(error / sigma) of position, velocity and attitude.

    python bench/tune_classes.py [helicopter fixed-wing car pedestrian multicopter]
"""

from __future__ import annotations

import json
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from gnssins.commands.init import write_template
from gnssins.config import IMU_PROFILES
from gnssins.io.trajectory import read_trajectory_csv
from gnssins.run.compare import compare
from gnssins.run.process import process_file
from gnssins.sim import VEHICLE_GRADE, VEHICLES, SimConfig, write_simulation
from gnssins.sim import simulate as run_simulation
from gnssins.sim.logger import LAYOUT
from gnssins.tuning.tune import tune, write_tuned
from gnssins.units import MGON

#: What each class's run changes from its defaults (the helicopter: 20 min at 200 Hz, as
#: bench/tune_grades.py).
FIELDS: dict[str, dict[str, float]] = {
    "helicopter": {"duration_s": 1200.0, "rest_s": 120.0, "imu_rate_hz": 200.0},
}
#: The classes whose IMU is written with its own time stamps instead of a logger's.
STAMPED = ("helicopter",)


def init_config(
    d: Path, grade: str, lever_arm: tuple[float, float, float], logger: bool = True
) -> Path:
    """``init --profile grade`` with the white noise 3x off, "estimate" for the mounting
    and the time offset, and the logger layout and tag (else the simulator's own
    time-stamped increments, ``imu.txt``)."""
    imu = d / ("imu.csv" if logger else "imu.txt")
    write_template(d / "init.toml", grade, str(imu), str(d / "gnss.pos"))
    text = (d / "init.toml").read_text()
    i = IMU_PROFILES[grade]
    layout = {
        "imu_format": '"text"',
        "# imu_timetag": f'imu_timetag = "{d / "imu.csv.tag"}"',
        **{k: json.dumps(v) for k, v in LAYOUT.items()},
    }
    for key, value in {
        "rpy_deg": '"estimate"',
        "time_offset_s": '"estimate"',
        "antenna_m": str(list(lever_arm)),
        "gyro_arw_deg_per_sqrt_h": f"{3 * i.gyro_arw_deg_per_sqrt_h:.6g}",
        "accel_vrw_mps_per_sqrt_h": f"{i.accel_vrw_mps_per_sqrt_h / 3:.6g}",
        **(layout if logger else {}),
    }.items():
        line = value if key.startswith("#") else f"{key} = {value}"
        text, n = re.subn(rf"(?m)^{key} = .*$", line, text, count=1)
        assert n == 1, key
    (d / "wrong.toml").write_text(text)
    return d / "wrong.toml"


def score(config: Path, truth_csv: Path, out: Path) -> str:
    """The run of ``config`` against the truth, one line."""
    result, _ = process_file(config, out_dir=out)
    s = json.loads((out / "summary.json").read_text())
    passes = (s["measurements"], s.get("reverse_measurements") or s["measurements"])
    used = [
        f"{g['used']}/{g['used'] + g['rejected']}" for g in (m["gnss_position"] for m in passes)
    ]
    sep = result.separation_ratio()
    traj = read_trajectory_csv(out / "trajectory.csv")
    truth = read_trajectory_csv(truth_csv)
    c = compare(traj, truth)
    keep = (traj.time >= truth.time[0]) & (traj.time <= truth.time[-1])
    assert traj.sd is not None
    dev, sd = c.deviations, traj.sd[keep]

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x**2)))

    st = c.stats()
    ratios = (
        rms(dev[:, 0:3] / sd[:, 0:3]),
        rms(dev[:, 4:7] / sd[:, 3:6]),
        rms(dev[:, 7:10] * MGON / sd[:, 6:9]),
    )
    fr = "" if sep is None else f", forward-reverse {max(sep):.2f} sigma"
    return (
        f"GNSS used {used[0]} / {used[1]}{fr}; {st['horizontal_m']['rms'] * 1000:.1f} mm, "
        f"{st['heading_mgon']['rms']:.1f} mgon; " + " / ".join(f"{x:.2f}" for x in ratios)
    )


def main(classes: list[str]) -> None:
    for vehicle in classes:
        grade = VEHICLE_GRADE[vehicle] or "navigation"
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)
            cfg = SimConfig.for_vehicle(vehicle, seed=7, **FIELDS.get(vehicle, {}))
            sim = run_simulation(cfg)
            logger = vehicle not in STAMPED
            write_simulation(sim, d, imu_format="logger" if logger else "text", truth_rate_hz=10.0)
            wrong = init_config(d, grade, cfg.lever_arm_m, logger)
            result = tune(wrong, workers=2)
            write_tuned(result, wrong, d / "tuned.toml")
            meta = json.loads((d / "simulation.json").read_text())
            m = result.config.imu_mounting
            print(
                f"{vehicle} ({grade}, {cfg.duration_s:g} s at {cfg.imu_rate_hz:g} Hz), tuned "
                f"in {result.seconds:.0f} s: mounting {m.rpy()} + {m.misalignment_deg}, "
                f"time offset {m.offset() * 1000:.1f} ms (true "
                f"{meta.get('logger_time_offset_s', 0.0) * 1000:.1f} ms)"
            )
            for n in result.notes:
                if n.startswith(("motion class", "bridging", "objectives")):
                    print(f"  note: {n}")
            for name, config in (("true model", d / "process.toml"), ("tuned", d / "tuned.toml")):
                print(f"  {name}: {score(config, d / 'truth.csv', d / name.replace(' ', '_'))}")
            sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1:] or list(VEHICLES))
