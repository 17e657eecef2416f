"""`gnssins compare`: zero against itself, exactly a known offset against a shifted copy,
CSV / SBET / KF-GINS .nav on either side, segments, JSON and plot through the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from gnssins import _core
from gnssins.io.sbet import sbet_records, write_sbet
from gnssins.io.trajectory import Trajectory, write_trajectory_csv
from gnssins.run.compare import NAMES, compare, read_any_trajectory
from gnssins.sim import SimConfig, simulate
from gnssins.units import DEG, MGON


@pytest.fixture(scope="module")
def truth():
    sim = simulate(SimConfig(duration_s=400.0, rest_s=60.0, imu_rate_hz=50.0, seed=2))
    return Trajectory(state=sim.truth.state[::5].copy())


def shifted(t, north_m=0.01, heading_mgon=2.0):
    s = t.state.copy()
    m, _ = _core.radii(np.ascontiguousarray(s[:, 1]))
    s[:, 1] += north_m / (m + s[:, 3])
    s[:, 9] = np.angle(np.exp(1j * (s[:, 9] + heading_mgon * MGON)))
    return Trajectory(state=s)


def test_itself_gives_zero(truth):
    for exact in (False, True):
        rep = compare(truth, truth, exact=exact).report()
        assert all(v["max"] < 1e-9 for v in rep["all"].values()), rep["all"]


def test_a_known_offset_comes_back_exactly(truth):
    c = compare(shifted(truth), truth)
    a = c.report()["all"]
    assert a["north_m"]["rms"] == pytest.approx(0.01, abs=1e-9)
    assert a["north_m"]["mean"] == pytest.approx(0.01, abs=1e-9)
    assert a["horizontal_m"]["max"] == pytest.approx(0.01, abs=1e-9)
    assert a["heading_mgon"]["rms"] == pytest.approx(2.0, abs=1e-6)
    assert a["heading_mgon"]["p95"] == pytest.approx(2.0, abs=1e-6)
    for k in ("east_m", "up_m", "roll_mgon", "pitch_mgon", "vn_mps"):
        assert a[k]["max"] < 1e-9, k
    # The other way round: the negative offset.
    assert compare(truth, shifted(truth)).report()["all"]["north_m"]["mean"] == pytest.approx(
        -0.01, abs=1e-9
    )


def test_interpolated_reference(truth):
    # A reference at every other epoch: the trajectory's odd epochs are interpolated.
    ref = Trajectory(state=truth.state[::2])
    c = compare(truth, ref)
    assert c.time.size == truth.state.shape[0] - (truth.state.shape[0] + 1) % 2
    rep = c.report()
    assert rep["static_start"]["north_m"]["max"] < 1e-6  # at rest nothing to interpolate
    assert rep["all"]["north_m"]["rms"] < 0.05  # linear between 0.2 s epochs in flight
    exact = compare(truth, ref, exact=True)
    assert exact.time.size == ref.state.shape[0]
    assert exact.report()["all"]["north_m"]["max"] < 1e-9


def test_segments(truth):
    c = compare(truth, truth)
    names = [n for n, _, _ in c.segments]
    assert names == ["static_start", "motion", "static_end"]
    t0 = truth.state[0, 0]
    own = compare(truth, truth, segments=[("first_minute", t0, t0 + 60.0)])
    assert list(own.report()) == ["all", "first_minute"]


def test_file_formats_on_either_side(truth, tmp_path):
    write_trajectory_csv(tmp_path / "t.csv", shifted(truth))
    write_sbet(tmp_path / "r.sbet", sbet_records(truth))
    s = truth.state
    nav = np.column_stack(
        [np.full(len(s), 2400), s[:, 0], s[:, 1:3] / DEG, s[:, 3], s[:, 4:7], s[:, 7:10] / DEG]
    )
    np.savetxt(tmp_path / "r.nav", nav, fmt="%.12f")
    for ref in ("r.sbet", "r.nav"):
        c = compare(read_any_trajectory(tmp_path / "t.csv"), read_any_trajectory(tmp_path / ref))
        a = c.report()["all"]
        assert a["north_m"]["mean"] == pytest.approx(0.01, abs=1e-5), ref
        assert a["heading_mgon"]["mean"] == pytest.approx(2.0, abs=1e-4), ref


def test_command_line(truth, tmp_path):
    write_trajectory_csv(tmp_path / "t.csv", shifted(truth))
    write_trajectory_csv(tmp_path / "r.csv", truth)
    cmd = [
        sys.executable,
        "-m",
        "gnssins",
        "compare",
        str(tmp_path / "t.csv"),
        str(tmp_path / "r.csv"),
    ]
    r = subprocess.run(
        [*cmd, "--json", "--plot", str(tmp_path / "d.png")], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert set(rep["all"]) == set(NAMES)
    assert set(rep["all"]["north_m"]) == {"rms", "mean", "max", "p95"}
    assert rep["all"]["north_m"]["mean"] == pytest.approx(0.01, abs=1e-5)
    assert (tmp_path / "d.png").stat().st_size > 10_000
    table = subprocess.run(cmd, capture_output=True, text=True)
    assert table.returncode == 0 and "heading_mgon" in table.stdout and "deg)" in table.stdout
    bad = subprocess.run([*cmd[:-1], str(tmp_path / "missing.csv")], capture_output=True, text=True)
    assert bad.returncode == 1 and "missing.csv: no such file" in bad.stderr
