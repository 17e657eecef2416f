"""The command line through a subprocess: help, simulate, demo, bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from gnssins.io.gnss import read_rtklib_pos
from gnssins.io.imu import read_imu


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "gnssins", *args], capture_output=True, text=True, cwd=cwd
    )


@pytest.mark.parametrize("cmd", [[], ["demo"], ["simulate"], ["init"], ["process"]])
def test_help(cmd):
    r = run(*cmd, "--help")
    assert r.returncode == 0 and "Usage: gnssins" in r.stdout
    if cmd:
        assert f"Examples:\n    gnssins {cmd[0]}" in r.stdout


def test_quiet_prints_nothing(tmp_path):
    r = run(
        "simulate",
        "--out",
        str(tmp_path / "s"),
        "--duration",
        "300",
        "--rest",
        "20",
        "--imu-rate",
        "20",
        "--imu-format",
        "npz",
        "--quiet",
    )
    assert r.returncode == 0 and r.stdout == "" and r.stderr == ""
    assert (tmp_path / "s" / "imu.npz").is_file()


def test_no_command_shows_the_commands():
    r = run()
    assert r.returncode == 1 and "process" in r.stderr and "simulate" in r.stderr


def test_simulate_writes_the_data_set(tmp_path):
    out = tmp_path / "sim"
    r = run(
        "simulate",
        "--out",
        str(out),
        "--duration",
        "400",
        "--rest",
        "30",
        "--imu-rate",
        "100",
        "--seed",
        "3",
        "--lever-arm",
        "0",
        "0",
        "-1",
        "--outage",
        "200",
        "230",
    )
    assert r.returncode == 0, r.stderr
    imu_txt, imu_npz = read_imu(out / "imu.txt"), read_imu(out / "imu.npz")
    assert imu_npz.shape == (40_000, 7)
    assert abs(imu_txt - imu_npz).max() < 1e-6
    g = read_rtklib_pos(out / "gnss.pos")
    # Epochs on the 0.2 s grid from the first to the last IMU sample, less the outage.
    assert len(g) == 1999 - 151
    meta = json.loads((out / "simulation.json").read_text())
    assert meta["config"]["seed"] == 3 and meta["config"]["outages_s"] == [[200.0, 230.0]]
    assert "truth.csv" in meta["files"]


def test_simulate_reruns_from_its_json(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert (
        run(
            "simulate",
            "--out",
            str(a),
            "--duration",
            "300",
            "--rest",
            "20",
            "--imu-rate",
            "50",
            "--imu-format",
            "npz",
        ).returncode
        == 0
    )
    r = run(
        "simulate", "--out", str(b), "--config", str(a / "simulation.json"), "--imu-format", "npz"
    )
    assert r.returncode == 0, r.stderr
    assert (read_imu(a / "imu.npz") == read_imu(b / "imu.npz")).all()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--duration", "100"], "too short"),
        (["--imu-rate", "0"], "imu_rate_hz"),
        (["--duration", "abc"], "'abc' is not a valid float"),
        (["--lat", "91"], "lat_deg"),
        (["--config", "missing.json"], "missing.json: no such file"),
        (["--imu-format", "xml"], "'xml' is not one of"),
        (
            ["--outlier-fraction", "2", "--duration", "300", "--rest", "20", "--imu-rate", "10"],
            "outlier_fraction",
        ),
    ],
)
def test_simulate_bad_input_is_one_line_and_writes_nothing(tmp_path, args, message):
    out = tmp_path / "out"
    r = run("simulate", "--out", str(out), *args, cwd=tmp_path)
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_bad_config_file(tmp_path):
    p = tmp_path / "c.json"
    p.write_text('{"duraton_s": 100}')
    r = run("simulate", "--out", str(tmp_path / "o"), "--config", str(p))
    assert r.returncode == 1 and "unknown simulation parameter(s): duraton_s" in r.stderr
    p.write_text("{not json")
    r = run("simulate", "--out", str(tmp_path / "o"), "--config", str(p))
    assert r.returncode == 1 and "not valid JSON" in r.stderr


def test_help_starts_without_the_heavy_imports():
    # `gnssins --help` (and every command's) imports click and the command table only:
    # numpy, pydantic, matplotlib, scipy, pyproj and dask load with the command that
    # needs them. (The start time is measured by `make bench`, not asserted here.)
    code = (
        "import sys; from gnssins.commands.cli import main; main(['--help']); "
        "print(sorted(m for m in ('numpy', 'pydantic', 'matplotlib', 'scipy', 'pyproj', "
        "'dask') if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]", r.stdout


def test_the_command_line_turns_numpys_huge_pages_off_unless_the_user_chose():
    # docs/architecture.md: NumPy's madvise(MADV_HUGEPAGE) makes a fresh large array slow
    # to fill where the kernel compacts memory at the fault.
    code = (
        "import os, sys; os.environ.pop('NUMPY_MADVISE_HUGEPAGE', None) if sys.argv[1] == 'unset' "
        "else os.environ.__setitem__('NUMPY_MADVISE_HUGEPAGE', '1'); "
        "from gnssins.commands.cli import main; main(['--help']); import numpy as np; "
        "print(np._core.multiarray._get_madvise_hugepage())"
    )
    for env, expected in (("unset", "False"), ("user", "True")):
        r = subprocess.run(
            [sys.executable, "-c", code, env], capture_output=True, text=True, timeout=60
        )
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip().splitlines()[-1] == expected, (env, r.stdout)
