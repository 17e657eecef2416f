"""The verdict of `gnssins process`: pass on good data; a GNSS solution in UTC against an
IMU in GPS time (18 s) and an IMU mounted upside down are named, with exit status 3 after
the products are written; a week off is named in the refusal."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib

import pytest
import tomli_w

from gnssins.errors import EXIT_FAILED
from gnssins.sim import SimConfig, simulate, write_simulation


def run(*args):
    return subprocess.run([sys.executable, "-m", "gnssins", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    d = tmp_path_factory.mktemp("quality")
    # Rest, take-off, two survey lines and a turn (the clock check needs a turn).
    sim = simulate(SimConfig(duration_s=900.0, rest_s=60.0, imu_rate_hz=100.0, seed=11))
    write_simulation(sim, d, imu_format="npz", truth_rate_hz=None)
    # The same GNSS as KF-GINS text: the one its process.toml reads.
    (d / "process.toml").write_text(
        (d / "process.toml").read_text().replace("gnss.pos", "gnss.txt")
    )
    return d


def shifted_gnss(d, name, seconds):
    """The GNSS file (KF-GINS text) with every time stamp moved by ``seconds``."""
    out = []
    for line in (d / "gnss.txt").read_text().splitlines():
        f = line.split()
        if f and not line.startswith("#"):
            f[0] = f"{float(f[0]) + seconds:.3f}"
        out.append(" ".join(f))
    (d / name).write_text("\n".join(out) + "\n")


def config(d, name, section, key, value):
    data = tomllib.loads((d / "process.toml").read_text())
    data.setdefault(section, {})[key] = value
    (d / name).write_text(tomli_w.dumps(data))
    return d / name


def test_good_data_pass(dataset, tmp_path):
    r = run("process", str(dataset / "process.toml"), "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert re.search(r"verdict\s+pass", r.stdout)
    q = json.loads((tmp_path / "o" / "summary.json").read_text())["quality"]
    assert q["verdict"] == "pass" and q["reasons"] == []


def test_gnss_in_utc_is_named_and_fails(dataset, tmp_path):
    # UTC is 18 s behind GPS time: the GNSS epochs carry times 18 s too early.
    shifted_gnss(dataset, "gnss_utc.txt", -18.0)
    cfg = config(dataset, "utc.toml", "input", "gnss", "gnss_utc.txt")
    r = run("process", str(cfg), "--out", str(tmp_path / "o"), "--quiet")
    print(r.stderr)
    assert r.returncode == EXIT_FAILED
    assert "verdict failed (products written)" in r.stderr and "UTC against GPS time" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    q = json.loads((tmp_path / "o" / "summary.json").read_text())["quality"]
    assert q["verdict"] == "failed"
    # The IMU time stamps would need -18 s to match the GNSS ones.
    assert q["figures"]["yaw_rate_lag_s"] == pytest.approx(-18.0, abs=0.2)
    assert (tmp_path / "o" / "trajectory.csv").is_file()


def test_upside_down_imu_is_named(dataset, tmp_path):
    cfg = config(dataset, "flipped.toml", "imu_mounting", "rpy_deg", [180.0, 0.0, 0.0])
    r = run("process", str(cfg), "--out", str(tmp_path / "o"), "--quiet")
    print(r.stderr)
    assert r.returncode == EXIT_FAILED
    assert "upside down" in r.stderr and "roll" in r.stderr


def test_a_week_off_is_named(dataset, tmp_path):
    shifted_gnss(dataset, "gnss_week.txt", 604800.0)
    cfg = config(dataset, "week.toml", "input", "gnss", "gnss_week.txt")
    r = run("process", str(cfg), "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 1 and "a GPS week off?" in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.long(42)
def test_tune_finds_and_names_the_utc_offset(dataset, tmp_path):
    shifted_gnss(dataset, "gnss_utc2.txt", -18.0)
    data = tomllib.loads((dataset / "process.toml").read_text())
    data["input"]["gnss"] = "gnss_utc2.txt"
    data["imu_mounting"]["time_offset_s"] = "estimate"
    (dataset / "utc_est.toml").write_text(tomli_w.dumps(data))
    out = tmp_path / "t.toml"
    args = ("--workers", "1", "--objective", "likelihood")
    r = run("tune", str(dataset / "utc_est.toml"), "--out", str(out), *args)
    assert r.returncode == 0, r.stderr
    assert "UTC against GPS time" in r.stdout
    text = out.read_text()
    assert re.search(r"(?m)^time_offset_s = -18\.0", text), text[:2000]
    # Processed with the offset found, the verdict passes.
    p = run("process", str(out), "--out", str(tmp_path / "o"), "--quiet")
    assert p.returncode == 0, p.stderr


def test_a_yaw_rate_lag_is_told_only_where_the_correlation_tells_one():
    """The lag of the best cross-correlation is a clock offset only where the yaw rate
    and the course rate correlate (issue 31: a walk's -30 s "lag" at correlation 0.0 was
    printed, and tune centred its time-offset scan there)."""
    import numpy as np

    from gnssins.run.kinematics import LAG_CORRELATION, kinematics, yaw_rate_lag

    sim = simulate(SimConfig(duration_s=900.0, rest_s=60.0, imu_rate_hz=50.0, seed=8))
    kin = kinematics(sim.gnss, None)
    late = sim.imu.copy()
    late[:, 0] -= 7.0  # the IMU clock 7 s behind: +7 s corrects it
    lag, corr = yaw_rate_lag(late, kin)
    assert lag == pytest.approx(7.0, abs=0.15) and corr > 0.9
    # Yaw rates that have nothing to do with the track: no lag told.
    noise = sim.imu.copy()
    noise[:, 3] = np.random.default_rng(1).normal(0.0, 1e-3, noise.shape[0])
    lag, corr = yaw_rate_lag(noise, kin)
    assert lag is None and corr < LAG_CORRELATION
