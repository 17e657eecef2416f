"""A run without a single GNSS position: `gnssins process` from known points (the antenna on
a surveyed mark in the first and the last rest), aided by GNSS velocities and the rests
alone; checked against the simulation's truth, with its own sigmas."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from gnssins import _core
from gnssins.commands.cli import main
from gnssins.io.trajectory import read_trajectory_csv
from gnssins.run.deviation import state_deviation
from gnssins.sim import SimResult, write_simulation


def gnssins(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gnssins", *args], capture_output=True, text=True, timeout=300
    )


def antenna_velocities(sim: SimResult, sd: float, seed: int) -> np.ndarray:
    """(k, 7) GNSS velocities of the true antenna track (central differences), with noise."""
    t, ant = sim.gnss.time_s, sim.gnss_truth
    m, n = _core.radii(np.ascontiguousarray(ant[:, 0]))
    r = np.gradient(ant, t, axis=0)
    v = np.column_stack(
        [r[:, 0] * (m + ant[:, 2]), r[:, 1] * (n + ant[:, 2]) * np.cos(ant[:, 0]), -r[:, 2]]
    )[1:-1]
    noise = np.random.default_rng(seed).normal(0.0, sd, v.shape)
    return np.column_stack([t[1:-1], v + noise, np.full(v.shape, sd)])


@pytest.fixture(scope="module")
def marks(short_sim: SimResult, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """The simulation's files, a velocity file, and a config without [input] gnss that
    names the true antenna positions in the first and last rest as known points."""
    d = tmp_path_factory.mktemp("marks")
    write_simulation(short_sim, d, imu_format="npz", truth_rate_hz=10.0)
    np.savetxt(d / "vel.txt", antenna_velocities(short_sim, 0.02, 0), fmt="%.6f")
    cfg = tomllib.loads((d / "process.toml").read_text())
    ant = short_sim.gnss_truth
    point = lambda a: [float(np.degrees(a[0])), float(np.degrees(a[1])), float(a[2])]  # noqa: E731
    cfg["input"] |= {"gnss": "", "gnss_velocity": "vel.txt"}
    cfg["alignment"] |= {
        "mode": "static",
        "start_lat_lon_deg_height_m": point(ant[0]),
        "end_lat_lon_deg_height_m": point(ant[-1]),
        "start_sd_neu_m": [0.01, 0.01, 0.02],
        "end_sd_neu_m": [0.01, 0.01, 0.02],
    }
    return d, cfg


def write(d: Path, name: str, cfg: dict) -> Path:
    p = d / name
    p.write_text(tomli_w.dumps(cfg))
    return p


def errors(short_sim: SimResult, out: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """rms of the error and of error / own sigma of north, east, down, vn, ve, vd."""
    traj = read_trajectory_csv(out / name)
    i = np.searchsorted(short_sim.truth.state[:, 0], traj.state[:, 0] - 1e-9)
    dev = state_deviation(traj.state, short_sim.truth.state[i])[:, :6]
    assert traj.sd is not None
    rms = lambda x: np.sqrt(np.mean(x**2, axis=0))  # noqa: E731
    return rms(dev), rms(dev / traj.sd[:, :6])


def test_a_run_without_gnss_positions_starts_and_ends_on_known_marks(marks, short_sim, tmp_path):
    d, cfg = marks
    out = tmp_path / "out"
    r = gnssins("process", str(write(d, "marks.toml", cfg)), "--out", str(out))
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["solution"] == "smoothed" and s["quality"]["verdict"] == "pass"
    assert s["measurements"]["gnss_position"]["used"] == 0
    assert s["measurements"]["gnss_velocity"]["used"] > 4000
    assert any("no GNSS positions" in n for n in s["input_notes"])
    rms, ratio = errors(short_sim, out, "trajectory.csv")
    rms_f, ratio_f = errors(short_sim, out, "forward.csv")
    print(f"smoothed rms {np.round(rms, 4)} err/sd {np.round(ratio, 2)}")
    print(f"forward  rms {np.round(rms_f, 4)} err/sd {np.round(ratio_f, 2)}")
    # 15 min on 2 cm/s velocities: a decimetre of horizontal drift, less when smoothed
    # between the two marks; the sigmas tell it.
    assert np.hypot(*rms[:2]) < np.hypot(*rms_f[:2]) < 0.3
    assert rms[2] < 0.15 and np.all(rms[3:6] < 0.003)
    assert np.all((ratio > 0.3) & (ratio < 1.6)) and np.all((ratio_f > 0.3) & (ratio_f < 1.6))
    # The reverse pass started on the end mark (through the lever arm, at the IMU).
    end = read_trajectory_csv(out / "reverse.csv").state[-1:]
    i = np.searchsorted(short_sim.truth.state[:, 0], end[:, 0] - 1e-9)
    assert np.all(np.abs(state_deviation(end, short_sim.truth.state[i])[0, :3]) < 0.05)


def test_without_an_end_mark_the_run_is_forward_only_and_says_why(marks, tmp_path):
    d, cfg = marks
    alone = {**cfg, "alignment": {**cfg["alignment"]}}
    del alone["alignment"]["end_lat_lon_deg_height_m"]
    out = tmp_path / "out"
    r = gnssins("process", str(write(d, "start.toml", alone)), "--out", str(out))
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["solution"] == "forward"
    assert "no known end position" in s["smoothing_note"]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"alignment": {"mode": "static"}}, "[input] gnss: missing"),
        ({"alignment": {"mode": "in_motion"}}, "in motion: needs the GNSS track"),
        ({"input": {"withhold_gnss_every_s": 60.0}}, "no GNSS solution to withhold"),
        ({"input": {"use_gnss_velocity": True}}, "use_gnss_velocity: there is no GNSS"),
        ({"alignment": {"start_lat_lon_deg_height_m": [91.0, 0.0, 0.0]}}, "latitude within"),
    ],
)
def test_a_run_without_gnss_is_refused_in_one_line_where_it_cannot_work(
    marks, tmp_path, capsys, change, message
):
    d, cfg = marks
    bad = {k: dict(v) if isinstance(v, dict) else v for k, v in cfg.items()}
    for section, keys in change.items():
        bad[section] |= keys
    if change == {"alignment": {"mode": "static"}}:
        del bad["alignment"]["start_lat_lon_deg_height_m"]
    out = tmp_path / "out"
    # In process (the command's own entry point): a refusal costs no interpreter start.
    status = main(["process", str(write(d, "bad.toml", bad)), "--out", str(out), "-q"])
    err = capsys.readouterr().err
    assert status != 0 and message in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


def test_tune_refuses_a_run_without_gnss_positions(marks, tmp_path, capsys):
    d, cfg = marks
    status = main(["tune", str(write(d, "tune.toml", cfg)), "--out", str(tmp_path / "t.toml")])
    err = capsys.readouterr().err
    assert status == 1 and "tune fits the model to the GNSS positions" in err, err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "t.toml").exists()
