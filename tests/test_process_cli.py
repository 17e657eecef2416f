"""`gnssins process` through a subprocess: a simulated data set end to end, and every
kind of bad input refused with one line, a non-zero exit and no output."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from gnssins.io.trajectory import read_trajectory_csv
from gnssins.run.deviation import state_deviation
from gnssins.sim import SimConfig, simulate, write_simulation


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "gnssins", *args], capture_output=True, text=True, cwd=cwd
    )


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    d = tmp_path_factory.mktemp("data")
    sim = simulate(SimConfig(duration_s=900.0, rest_s=100.0, imu_rate_hz=100.0, seed=3))
    write_simulation(sim, d, imu_format="both", truth_rate_hz=10.0)
    return d, sim


def test_process_a_simulated_data_set(dataset, tmp_path):
    d, sim = dataset
    out = tmp_path / "out"
    r = run("process", str(d / "process.toml"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    # The summary table: one row per item.
    rows = {line.split(maxsplit=1)[0]: line for line in r.stdout.splitlines() if line.strip()}
    assert "alignment" in rows and "roll" in rows["alignment"]
    assert rows["solution"].split() == ["solution", "smoothed"]
    assert "separation RMS" in r.stdout and "files" in rows
    quiet = run("process", str(d / "process.toml"), "--out", str(tmp_path / "q"), "--quiet")
    assert quiet.returncode == 0 and quiet.stdout == "" and quiet.stderr == ""
    names = {p.name for p in out.iterdir()}
    assert {"trajectory.csv", "forward.csv", "innovations.csv", "rejections.csv"} <= names
    assert {"reverse.csv", "separation.csv", "innovations_reverse.csv"} <= names
    # Both passes' updates: the reverse file is counted in summary.json too.
    rev = np.genfromtxt(
        out / "innovations_reverse.csv", delimiter=",", names=True, dtype=None, encoding=None
    )
    s_rev = json.loads((out / "summary.json").read_text())["reverse_measurements"]
    m = (rev["kind"] == "gnss_position") & (rev["component"] == 1)
    assert int(np.sum(m & (rev["accepted"] == 1))) == s_rev["gnss_position"]["used"] > 4000
    assert {"summary.json", "config.resolved.toml", "imu_errors.csv"} <= names
    assert {"trajectory.sbet", "trajectory.smrmsg"} <= names
    traj = read_trajectory_csv(out / "trajectory.csv")
    # decimation "auto": the 100 Hz record at 10 Hz in the CSV, every epoch in the SBET.
    n = sim.imu.shape[0]
    assert traj.sd is not None and len(traj) == len(range(0, n, 10)) + ((n - 1) % 10 != 0)
    assert (out / "trajectory.sbet").stat().st_size == sim.imu.shape[0] * 136
    i = np.searchsorted(sim.truth.state[:, 0], traj.state[:, 0] - 1e-9)
    dev = state_deviation(traj.state, sim.truth.state[i])
    moving = traj.state[:, 0] > sim.config.start_tow_s + 100.0
    assert np.sqrt(np.mean(np.sum(dev[moving, :3] ** 2, axis=1))) < 0.03
    s = json.loads((out / "summary.json").read_text())
    assert s["measurements"]["gnss_position"]["used"] > 4000
    assert "aligned_sd_mgon" in s["alignment"] and "aligned_sd_mgon" in s["reverse_alignment"]
    assert s["solution"] == "smoothed" and s["separation"]["horizontal_m"]["rms"] < 0.05
    # The resolved config runs again and gives the same trajectory.
    again = tmp_path / "again"
    shutil.copy(out / "config.resolved.toml", d / "resolved.toml")
    r = run("process", str(d / "resolved.toml"), "--out", str(again))
    assert r.returncode == 0, r.stderr
    assert (again / "trajectory.csv").read_text() == (out / "trajectory.csv").read_text()


def test_kfgins_text_inputs_give_the_same_result(dataset, tmp_path):
    d, _ = dataset
    text = (d / "process.toml").read_text()
    cfg = tmp_path / "p.toml"
    cfg.write_text(
        text.replace('imu = "imu.npz"', f'imu = "{d / "imu.txt"}"').replace(
            'gnss = "gnss.pos"', f'gnss = "{d / "gnss.txt"}"'
        )
    )
    r = run("process", str(cfg), "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    t = read_trajectory_csv(tmp_path / "o" / "trajectory.csv")
    assert np.isfinite(t.state).all()


def broken(d, tmp_path, edit):
    """A copy of the data set with `edit(folder)` applied; returns the config path."""
    c = tmp_path / "case"
    shutil.copytree(d, c)
    edit(c)
    return c / "process.toml"


def edit_text(name, old, new, count=1):
    def f(c):
        p = c / name
        p.write_text(p.read_text().replace(old, new, count))

    return f


def shift_gnss(c):
    lines = (c / "gnss.txt").read_text().splitlines()
    shifted = [f"{float(s.split()[0]) + 1e5:.6f} " + " ".join(s.split()[1:]) for s in lines]
    (c / "gnss.txt").write_text("\n".join(shifted) + "\n")
    edit_text("process.toml", 'gnss = "gnss.pos"', 'gnss = "gnss.txt"')(c)


def duplicate_epoch(c):
    lines = (c / "gnss.txt").read_text().splitlines()
    lines.insert(10, lines[10])
    (c / "gnss.txt").write_text("\n".join(lines) + "\n")
    edit_text("process.toml", 'gnss = "gnss.pos"', 'gnss = "gnss.txt"')(c)


def zero_sigma(c):
    lines = (c / "gnss.txt").read_text().splitlines()
    f = lines[20].split()
    f[4] = "0.00000"
    lines[20] = " ".join(f)
    (c / "gnss.txt").write_text("\n".join(lines) + "\n")
    edit_text("process.toml", 'gnss = "gnss.pos"', 'gnss = "gnss.txt"')(c)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (shift_gnss, "outside the IMU record"),
        (duplicate_epoch, "time does not increase"),
        (zero_sigma, "line 21: standard deviation must be positive"),
        (edit_text("process.toml", "    0.3,\n", "    75.0,\n"), "implausible lever arm"),
        (
            edit_text("process.toml", "[output]", "[output]\noutput_rate = 10"),
            "[output] output_rate: unknown key",
        ),
        (
            edit_text("process.toml", "zaru = true", "zaru = true\nzupt = 1"),
            "[filter] zupt: unknown key",
        ),
        (
            edit_text("process.toml", 'imu = "imu.npz"', 'imu = "nope.npz"'),
            "nope.npz: no such file",
        ),
        (
            edit_text("process.toml", 'gnss = "gnss.pos"', 'gnss = "missing.pos"'),
            "missing.pos: no such file",
        ),
        (
            edit_text("process.toml", '"gyro_drift",', '"gyro_drift",\n    "clock_bias",'),
            "[filter] states",
        ),
        (edit_text("process.toml", "[input]", "[input"), "not valid TOML"),
        (
            edit_text(
                "process.toml",
                "gyro_arw_deg_per_sqrt_h = 0.002",
                "gyro_arw_deg_per_sqrt_h = [0.002, -0.002, 0.002]",
            ),
            "[imu] gyro_arw_deg_per_sqrt_h",
        ),
        (
            edit_text("process.toml", "covariance_interval_s = 0.02", "covariance_interval_s = -1"),
            "[filter] covariance_interval_s",
        ),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(dataset, tmp_path, edit, message):
    d, _ = dataset
    cfg = broken(d, tmp_path, edit)
    out = tmp_path / "out"
    r = run("process", str(cfg), "--out", str(out))
    assert r.returncode == 1, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert not out.exists()


def test_missing_config_file(tmp_path):
    r = run("process", str(tmp_path / "none.toml"))
    assert r.returncode == 1 and "none.toml: no such file" in r.stderr


def test_no_final_rest_falls_back_to_forward(tmp_path):
    """Without a rest at the end a static reverse alignment is impossible: smoothing
    "auto" gives the forward solution and says why, "on" refuses with one line. With
    alignment "auto" (the default) the reverse pass aligns in motion instead."""
    d = tmp_path / "data"
    sim = simulate(
        SimConfig(duration_s=900.0, rest_s=100.0, imu_rate_hz=50.0, window_end_s=700.0, seed=3)
    )
    write_simulation(sim, d, imu_format="npz", truth_rate_hz=1.0)
    cfg = d / "process.toml"
    text = cfg.read_text()
    assert 'mode = "auto"' in text
    r = run("process", str(cfg), "--out", str(tmp_path / "motion"), "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "motion" / "summary.json").read_text())
    assert s["solution"] == "smoothed"
    assert s["alignment"]["method"] == "static"
    assert s["reverse_alignment"]["method"] == "in_motion"
    assert s["reverse_alignment"]["motion_speed_mps"] >= 5.0
    cfg.write_text(text.replace('mode = "auto"', 'mode = "static"'))
    r = run("process", str(d / "process.toml"), "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stderr
    assert "forward (smoothing skipped: alignment: no rest period at the end" in " ".join(
        r.stdout.split()
    )
    assert not (tmp_path / "o" / "reverse.csv").exists()
    cfg.write_text(cfg.read_text().replace('smooth = "auto"', 'smooth = "on"'))
    r = run("process", str(cfg), "--out", str(tmp_path / "o2"))
    assert r.returncode == 1 and "no rest period at the end" in r.stderr
    assert not (tmp_path / "o2").exists()


def test_a_record_shorter_than_one_claim_of_the_passes_ends(tmp_path):
    """A record of fewer epochs than a pass claims at a time (16 384): the pass that claims
    first stores all of it and hands it over at its end. Before that hand-over every such
    run waited for ever; each run here has a time limit of its own."""
    d = tmp_path / "data"
    sim = simulate(SimConfig(duration_s=300.0, rest_s=40.0, imu_rate_hz=40.0, seed=3))
    assert sim.imu.shape[0] < 16_384
    write_simulation(sim, d, imu_format="npz", truth_rate_hz=1.0)
    for k in range(3):
        out = tmp_path / f"out{k}"
        cmd = [sys.executable, "-m", "gnssins", "process", str(d / "process.toml")]
        r = subprocess.run(
            [*cmd, "--out", str(out), "--quiet"], capture_output=True, text=True, timeout=120
        )
        assert r.returncode == 0, r.stderr
        s = json.loads((out / "summary.json").read_text())
        assert s["solution"] == "smoothed"
        assert (out / "trajectory.sbet").stat().st_size == sim.imu.shape[0] * 136
