"""`gnssins tune` on the real recordings (../shared/data/real; skipped without it), from
configs that hold only what a user knows: the file layout, the time tag, the antenna
lever arm, and "estimate" for the mounting and the time offset; no noise values. Bounds
as measured on 2026-12-15 and 2026-12-17 against the hand-tuned examples (examples/)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from gnssins.config import load_config
from gnssins.io.imu import mounting_matrix

from .once import CAR_TUNE, run_once

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real"
CAR = REAL / "rtklibexplorer-drive0708"
UAV = REAL / "umn-thor-flight75" / "thor_flight75.mat"


def gnssins(*args):
    r = subprocess.run([sys.executable, "-m", "gnssins", *args], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r


def tune_and_process(cfg: Path, tmp_path: Path, **inputs: object) -> tuple[Path, dict]:
    """Tunes ``cfg``, then processes the tuned config with the ``inputs`` keys set in
    its [input]; the tuned config and the summary."""
    tuned = tmp_path / "tuned.toml"
    # In one process (the README's tunes run on a local cluster of two).
    gnssins("tune", str(cfg), "--out", str(tuned), "--workers", "1", "--quiet")
    return tuned, process_tuned(tuned, tmp_path, **inputs)


def process_tuned(tuned: Path, tmp_path: Path, **inputs: object) -> dict:
    """Processes the ``tuned`` config (its input paths read from its folder) with the
    ``inputs`` keys set in its [input] into ``tmp_path``; the summary."""
    data = tomllib.loads(tuned.read_text())
    for k, v in data["input"].items():
        if k in ("imu", "gnss", "imu_timetag", "gnss_velocity", "heading", "reference"):
            data["input"][k] = str((tuned.parent / v).resolve())
    data["input"].update(inputs)
    run = tmp_path / "run.toml"
    run.write_text(tomli_w.dumps(data))
    gnssins("process", str(run), "--out", str(tmp_path / "out"), "--quiet")
    return json.loads((tmp_path / "out" / "summary.json").read_text())


@pytest.mark.long(36)
@pytest.mark.skipif(not CAR.is_dir(), reason="shared real data not present")
def test_car_from_the_file_layout_alone(tmp_path, tmp_path_factory):
    """examples/car-drive0708/tune.toml: the README's run, shared with its test."""
    r = run_once(tmp_path_factory, CAR_TUNE)
    assert r.returncode == 0, r.stderr
    tuned = r.cwd / "car.tuned.toml"
    s = process_tuned(tuned, tmp_path, withhold_gnss_every_s=60.0)
    got = load_config(tuned)
    example = load_config(ROOT / "examples" / "car-drive0708" / "process.toml")
    m, e = got.imu_mounting, example.imu_mounting
    d = (
        mounting_matrix(m.rpy(), m.misalignment_deg)
        @ mounting_matrix(e.rpy(), e.misalignment_deg).T
    )
    angle = np.degrees(np.arccos(np.clip((np.trace(d) - 1.0) / 2.0, -1.0, 1.0)))
    w = s["withheld_gnss"]
    print(m, f"{angle:.2f} deg from the example", w["forward"]["max_m"], w["final"]["max_m"])
    # Measured 0.72 deg (yaw 4.98 against the example's 5.69: at 5.69 the velocity points
    # 0.67 deg right of x, at 5.0 along it) and -0.268 s (the example's -0.257 s).
    assert angle <= 1.0
    assert m.offset() == pytest.approx(e.offset(), abs=0.020)
    assert got.filter.nhc and got.static_detection.imu_alone_in_gnss_gaps
    # 15 s outages every 60 s: smoothed measured 0.37 m (goal 0.45, the example 0.44);
    # forward 1.95 m, RMS 0.53 m (the example 1.99 / 0.74 m; 2.62 / 0.61 m before the
    # tuner fitted the slip and the suspension pitch per acceleration, -0.17 and +0.35
    # deg per m/s^2; 1.49 / 0.45 m before the rests' white noise came from the band's
    # periodogram, 2026-12-21). Over six window offsets (0-50 s) the forward RMS is 0.98 m
    # (0.92 before; the goal 0.75 m).
    assert got.filter.nhc_pitch_deg_per_mps2 == pytest.approx(0.35, abs=0.1)
    assert w["final"]["max_m"] <= 0.45
    assert w["forward"]["max_m"] <= 2.0 and w["forward"]["rms_m"] <= 0.55
    assert s["quality"]["verdict"] in ("pass", "doubtful")


UAV_CONFIG = f"""
[input]
imu = "{UAV}"
imu_format = "umn_mat"
gnss = "{UAV}"
gnss_format = "umn_mat"
use_gnss_velocity = true
reference = "{UAV}"

[imu_mounting]
rpy_deg = "estimate"
time_offset_s = "estimate"
"""


@pytest.mark.long(27)
@pytest.mark.skipif(not UAV.is_file(), reason="shared real data not present")
def test_uav_from_the_file_layout_alone(tmp_path):
    cfg = tmp_path / "uav.toml"
    cfg.write_text(UAV_CONFIG)
    tuned, s = tune_and_process(cfg, tmp_path)
    got = load_config(tuned)
    assert got.imu_mounting.rpy() == (0.0, 0.0, 0.0)
    assert not got.filter.nhc  # a banking aircraft
    g, r = s["measurements"]["gnss_position"], s["reverse_measurements"]["gnss_position"]
    print(g, r, s["separation"]["horizontal_m"]["rms"], got.imu_mounting)
    # Measured 0 and 0 rejected, 1.36 m (the example: 0, 0, 1.42 m).
    assert g["rejected"] <= 5 and r["rejected"] <= 5
    assert s["separation"]["horizontal_m"]["rms"] <= 2.0
    from gnssins.io.trajectory import read_trajectory_csv
    from gnssins.io.umn import read_umn_mat
    from gnssins.run.compare import compare

    f = read_umn_mat(UAV)
    v = f.gnss.vel_neu_mps
    assert v is not None
    fast = f.gnss.time_s[np.hypot(v[:, 0], v[:, 1]) > 10.0]
    traj = read_trajectory_csv(tmp_path / "out" / "trajectory.csv")
    airborne = [("airborne", float(fast[0]), float(fast[-1]))]
    c = compare(traj, f.ekf, segments=airborne).report()["airborne"]
    print({k: round(x["rms"], 2) for k, x in c.items()})
    # Against the onboard EKF while airborne, measured roll 1336, pitch 617, heading
    # 2082 mgon (1.20, 0.56, 1.87 deg), 0.97 m horizontal (the example: 916, 421, 2017
    # mgon, 1.07 m).
    assert c["roll_mgon"]["rms"] <= 1700.0 and c["pitch_mgon"]["rms"] <= 850.0
    assert c["heading_mgon"]["rms"] <= 2800.0 and c["horizontal_m"]["rms"] <= 1.5
    # Most of the roll difference is the time offset itself: the EKF runs on the flight
    # computer's clock, as the IMU does, and the tuner moved the IMU by +55.5 ms against
    # that clock's fit to GPS time (at 20-30 deg/s of roll rate, 55 ms is 1-1.5 deg). On
    # the IMU's clock (shifted by the same offset) the EKF is 997 / 535 / 1974 mgon away
    # (its positions, tied to the GPS fixes, then 1.51 m).
    st = f.ekf.state.copy()
    st[:, 0] += got.imu_mounting.offset()
    on_imu_clock = dataclasses.replace(f.ekf, state=st)
    c = compare(traj, on_imu_clock, segments=airborne).report()["airborne"]
    print({k: round(x["rms"], 2) for k, x in c.items()})
    assert c["roll_mgon"]["rms"] <= 1150.0 and c["pitch_mgon"]["rms"] <= 650.0
    assert c["heading_mgon"]["rms"] <= 2300.0
