"""`gnssins montecarlo`: 50 seeds of a 15 min 100 Hz flight on a local Dask cluster of
two processes; the time-averaged NEES of position, velocity and attitude must lie in
its chi-square 95 % band (measured 2026-12-15: 2.79, 2.75, 3.00 in 2.36-3.72)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gnssins.commands.montecarlo import nees_band

from .once import MONTECARLO, run_once


def test_the_band_is_the_chi_square_quantiles():
    # Tables of the chi-square distribution: 3 degrees of freedom, 2.5 % and 97.5 %:
    # 0.2158 and 9.348; 150 degrees of freedom: 117.98 and 185.80.
    assert nees_band(1) == pytest.approx((0.2158, 9.348), abs=1e-3)
    lo, hi = nees_band(50)
    assert (lo * 50, hi * 50) == pytest.approx((117.98, 185.80), abs=0.05)


@pytest.mark.long(23)
def test_fifty_runs_have_honest_sigmas(tmp_path_factory):
    """The README's run (shared with its test)."""
    r = run_once(tmp_path_factory, MONTECARLO)
    assert r.returncode == 0, r.stderr
    out = r.cwd / "mc"
    doc = json.loads((out / "montecarlo.json").read_text())
    print(json.dumps(doc["summary"]))
    assert doc["runs"] == 50 and len(doc["per_run"]) == 50
    assert doc["simulation"]["duration_s"] == 900.0 and doc["simulation"]["imu_rate_hz"] == 100.0
    assert len({p["seed"] for p in doc["per_run"]}) == 50
    for group in ("position", "velocity", "attitude"):
        s = doc["summary"][group]
        lo, hi = s["band"]
        assert lo <= s["mean_nees"] <= hi, (group, s)
        assert 0.8 <= s["rms_err_over_sigma"]["mean"] <= 1.2, (group, s)
    assert (out / "report.html").is_file() and (out / "plots" / "nees.png").is_file()
    assert len((out / "runs.csv").read_text().splitlines()) == 51


NAV = Path(__file__).parent / "data" / "nav" / "SkydelRINEX_S_20238959_7200S_GN.rnx"


def _montecarlo(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gnssins", "montecarlo", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.long(10)
def test_tight_coupling_with_the_carrier_has_honest_sigmas(tmp_path):
    """Twelve seeds of a 15 min flight from 2023-01-08 10:10 GPST with raw observations
    of tests/data/nav's GPS orbits, processed tightly coupled with the carrier phase
    differences (the true model): every group's time-averaged NEES in its band
    (measured 2026-12-21: 2.86, 2.46, 3.65 in 1.78-4.54; loosely coupled 2.80, 2.71,
    3.82). (At 600 s every coupling's attitude is overconfident, loose too: 8.2, 7.0.)"""
    (tmp_path / "tight.json").write_text(
        json.dumps(
            {
                "duration_s": 900.0,
                "rest_s": 120.0,
                "imu_rate_hz": 100.0,
                "gps_week": 2244,
                "start_tow_s": 36_600.0,
                "raw_nav": [str(NAV)],
            }
        )
    )
    args = ("--runs", "12", "--config", "tight.json", "--workers", "2", "-q")
    r = _montecarlo(*args, "--coupling", "tight", "--out", "mc", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "mc" / "montecarlo.json").read_text())
    print(json.dumps(doc["summary"]))
    assert doc["runs"] == 12 and doc["simulation"]["raw_carrier_sd_m"] == 0.003
    for group in ("position", "velocity", "attitude"):
        s = doc["summary"][group]
        lo, hi = s["band"]
        assert lo <= s["mean_nees"] <= hi, (group, s)
        assert 0.8 <= s["rms_err_over_sigma"]["mean"] <= 1.2, (group, s)
    # Without raw observations there is nothing to couple tightly: one line, exit 1.
    (tmp_path / "loose.json").write_text(json.dumps({"duration_s": 600.0}))
    r = _montecarlo("--runs", "2", "--config", "loose.json", "--coupling", "tight", cwd=tmp_path)
    assert r.returncode == 1 and "raw_nav" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "montecarlo-out").exists()
