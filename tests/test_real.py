"""The real recordings end to end (../shared/data/real: the car drive and the UAV
flight; skipped where the shared data is not present): the examples/ configurations run
as they are, against bounds measured on 2026-12-13: the car's outage bounds are the
issue's goals (smoothed <= 0.5 m, forward <= 2 m; measured 0.44 and 1.99 m), the others
regression guards."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real"
CAR = REAL / "rtklibexplorer-drive0708"
EXAMPLE = ROOT / "examples" / "car-drive0708"

pytestmark = pytest.mark.skipif(not CAR.is_dir(), reason="shared real data not present")


def process(config: Path, data: Path, tmp_path: Path) -> dict:
    """Runs an example configuration on the shared recording ``data`` (a folder or file
    under ../shared/data/real) into tmp_path/out; its summary."""
    # The example's paths assume the repository beside the shared folder; point them at it.
    relative = "../../../shared/data/real/" + data.relative_to(REAL).as_posix()
    text = config.read_text(encoding="utf-8").replace(relative, data.as_posix())
    cfg = tmp_path / config.name
    cfg.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "gnssins", "process", str(cfg), "--out", str(out), "-q"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    return json.loads((out / "summary.json").read_text())


def residual_ratios(out: Path, kind: str) -> np.ndarray:
    """rms(innovation / its sigma) per component of the forward pass's ``kind`` updates."""
    inn = np.genfromtxt(
        out / "innovations.csv", delimiter=",", names=True, dtype=None, encoding=None
    )
    m = inn["kind"] == kind
    z = [
        inn["nu"][m & (inn["component"] == k)] / inn["sd"][m & (inn["component"] == k)]
        for k in (1, 2, 3)
    ]
    return np.array([np.sqrt(np.mean(c**2)) for c in z])


def test_car_drive_runs_with_few_rejections(tmp_path):
    s = process(EXAMPLE / "process.toml", CAR, tmp_path)
    g = s["measurements"]["gnss_position"]
    print(g, s["separation"]["horizontal_m"]["rms"], s["alignment"]["method"])
    assert s["solution"] == "smoothed" and s["alignment"]["method"] == "in_motion"
    assert g["used"] + g["rejected"] == 2184 and g["rejected"] <= 50
    assert s["measurements"]["nhc"]["used"] > 2000
    assert s["separation"]["horizontal_m"]["rms"] <= 0.15
    assert any("imu_1934.csv.tag" in n for n in s["input_notes"])
    # The separation is within its sigma (forward and reverse are independent).
    from gnssins.io.trajectory import read_trajectory_csv
    from gnssins.run.deviation import state_deviation

    f = read_trajectory_csv(tmp_path / "out" / "forward.csv")
    r = read_trajectory_csv(tmp_path / "out" / "reverse.csv")
    assert f.sd is not None and r.sd is not None
    d = state_deviation(f.state, r.state)
    d[:, 6:9] *= np.pi / 200_000.0
    ratio = np.sqrt(np.mean((d / np.hypot(f.sd, r.sd)) ** 2, axis=0))
    print("rms(separation / sigma)", np.round(ratio, 2))
    assert np.all(ratio[[0, 1, 2, 6, 7, 8]] <= 2.0)
    # The position residuals against RTK (forward pass, before each update) are within
    # their sigma: measured 0.89 / 0.75 / 1.10 north / east / up.
    rms = residual_ratios(tmp_path / "out", "gnss_position")
    print("rms(residual / sigma)", np.round(rms, 2))
    assert np.all((rms > 0.5) & (rms < 1.5))


def test_car_drive_with_simulated_outages(tmp_path):
    s = process(EXAMPLE / "outages.toml", CAR, tmp_path)
    w = s["withheld_gnss"]
    print({k: (round(v["rms_m"], 3), round(v["max_m"], 3)) for k, v in w.items()})
    assert len(w["final"]["windows"]) >= 8
    assert w["final"]["max_m"] <= 0.5 and w["final"]["rms_m"] <= 0.2
    assert w["forward"]["max_m"] <= 2.0 and w["forward"]["rms_m"] <= 0.85


UAV = REAL / "umn-thor-flight75" / "thor_flight75.mat"


@pytest.mark.skipif(not UAV.is_file(), reason="shared real data not present")
def test_uav_file_is_read_and_its_clock_fitted():
    from gnssins.io.umn import read_umn_mat

    f = read_umn_mat(UAV)
    # 50 Hz IMU over 696 s, a fix about every second, the EKF from its first valid row.
    assert f.imu.shape == (34811, 7) and len(f.gnss.time_s) == 674
    assert np.median(np.diff(f.imu[:, 0])) == pytest.approx(0.02, rel=1e-3)
    assert abs(f.clock[1] - 1.0) < 1e-3 and f.clock_rms_s < 0.05
    assert len(f.ekf) > 33000 and np.all(np.diff(f.ekf.time) > 0)


@pytest.mark.skipif(not UAV.is_file(), reason="shared real data not present")
def test_uav_flight_runs_and_its_attitude_agrees_with_the_onboard_ekf(tmp_path):
    s = process(ROOT / "examples" / "uav-thor75" / "process.toml", UAV, tmp_path)
    out = tmp_path / "out"
    g = s["measurements"]["gnss_position"]
    assert s["alignment"]["method"] == "in_motion" and g["rejected"] <= 5
    assert s["reverse_measurements"]["gnss_position"]["rejected"] <= 5
    assert s["reverse_measurements"]["zupt"]["rejected"] <= 5
    assert any("before the first GNSS epoch" in n for n in s["input_notes"])
    # Measured 1.42 m (10.7 m before the GNSS velocities joined the static test).
    assert s["separation"]["horizontal_m"]["rms"] <= 3.0
    # Residuals against GPS before each update, against their sigma: positions (sigma
    # 2.5 / 2.5 / 5 m assumed, measured 0.36 / 0.22 / 0.36) and velocities (0.4 m/s,
    # measured 0.77 / 0.71 / 0.87).
    for kind, lo in (("gnss_position", 0.1), ("gnss_velocity", 0.5)):
        rms = residual_ratios(out, kind)
        print(kind, "rms(residual / sigma)", np.round(rms, 2))
        assert np.all((rms > lo) & (rms < 1.5)), kind
    # Against the onboard EKF while airborne (GPS faster than 10 m/s): degree-level
    # agreement (1 deg = 1111 mgon). On the ground the heading differs by tens of degrees.
    from gnssins.io.trajectory import read_trajectory_csv
    from gnssins.io.umn import read_umn_mat
    from gnssins.run.compare import compare

    f = read_umn_mat(UAV)
    v = f.gnss.vel_neu_mps
    assert v is not None
    fast = f.gnss.time_s[np.hypot(v[:, 0], v[:, 1]) > 10.0]
    c = compare(
        read_trajectory_csv(out / "trajectory.csv"),
        f.ekf,
        segments=[("airborne", float(fast[0]), float(fast[-1]))],
    ).report()["airborne"]
    print(g, {k: round(x["rms"], 2) for k, x in c.items()})
    # Measured roll 0.82, pitch 0.38, heading 1.82 deg, horizontal 1.07 m.
    assert c["roll_mgon"]["rms"] <= 1111.0 and c["pitch_mgon"]["rms"] <= 667.0
    assert c["heading_mgon"]["rms"] <= 2500.0
    assert c["horizontal_m"]["rms"] <= 1.5
