"""The car recording end to end (../shared/data/real/rtklibexplorer-drive0708, skipped
where the shared data is not present): examples/car-drive0708/*.toml run as they are,
against bounds measured on 2026-12-13 (regression guards, not the issue's goals: the
forward outage goal of 2 m is not met yet)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CAR = ROOT.parent / "shared" / "data" / "real" / "rtklibexplorer-drive0708"
EXAMPLE = ROOT / "examples" / "car-drive0708"

pytestmark = pytest.mark.skipif(not CAR.is_dir(), reason="shared real data not present")


def process(name: str, tmp_path: Path) -> dict:
    # The example's paths assume the repository beside the shared folder; point them at it.
    text = (
        (EXAMPLE / name)
        .read_text(encoding="utf-8")
        .replace("../../../shared/data/real/rtklibexplorer-drive0708", CAR.as_posix())
    )
    cfg = tmp_path / name
    cfg.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-m", "gnssins", "process", str(cfg), "--out", str(out), "-q"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    return json.loads((out / "summary.json").read_text())


def test_car_drive_runs_with_few_rejections(tmp_path):
    s = process("process.toml", tmp_path)
    g = s["measurements"]["gnss_position"]
    print(g, s["separation"]["horizontal_m"]["rms"], s["alignment"]["method"])
    assert s["solution"] == "smoothed" and s["alignment"]["method"] == "in_motion"
    assert g["used"] + g["rejected"] == 2184 and g["rejected"] <= 110
    assert s["measurements"]["nhc"]["used"] > 2000
    assert s["separation"]["horizontal_m"]["rms"] <= 0.45
    assert any("imu_1934.csv.tag" in n for n in s["input_notes"])


def test_car_drive_with_simulated_outages(tmp_path):
    s = process("outages.toml", tmp_path)
    w = s["withheld_gnss"]
    print({k: (round(v["rms_m"], 3), round(v["max_m"], 3)) for k, v in w.items()})
    assert len(w["final"]["windows"]) >= 8
    assert w["final"]["max_m"] <= 0.6 and w["final"]["rms_m"] <= 0.25
    assert w["forward"]["max_m"] <= 8.0
