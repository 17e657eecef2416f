"""SBET and smrmsg: the full-rate products the core writes while the filter runs (forward
or smoothed, in time order), and the readers and writers for arrays."""

from __future__ import annotations

import numpy as np
import pytest

from gnssins.config import AlignmentSection
from gnssins.errors import FileFormatError
from gnssins.io.sbet import (
    ARCMIN,
    read_sbet,
    read_sbet_records,
    read_smrmsg_records,
    sbet_records,
    smrmsg_records,
    write_sbet,
    write_smrmsg,
)
from gnssins.io.trajectory import Trajectory
from gnssins.run.process import process_file, run
from gnssins.sim import SimConfig, filter_config, simulate, write_simulation


@pytest.fixture(scope="module")
def flight():
    return simulate(SimConfig(duration_s=600.0, rest_s=60.0, imu_rate_hz=100.0, seed=4))


def config(sim, decimation=1, smooth="auto"):
    return filter_config(sim.config, ["accel_bias", "gyro_drift"], decimation, smooth=smooth)


@pytest.mark.parametrize("smooth", ["on", "off"])
def test_sbet_holds_the_solution_at_every_imu_epoch(flight, tmp_path, smooth):
    sbet, smrmsg = tmp_path / "t.sbet", tmp_path / "t.smrmsg"
    r = run(config(flight, 7, smooth), flight.imu, flight.gnss, sbet=sbet, smrmsg=smrmsg)
    assert r.smoothed == (smooth == "on")
    rec = read_sbet_records(sbet)
    n = flight.imu.shape[0]
    assert rec.shape == (n, 17)
    np.testing.assert_array_equal(rec[:, 0], flight.imu[:, 0])
    # The decimated arrays are the same epochs of the same solution.
    k = np.searchsorted(rec[:, 0], r.trajectory.time)
    np.testing.assert_array_equal(k[:-1] % 7, 0)
    np.testing.assert_allclose(rec[k, 0:10], r.trajectory.state, rtol=0, atol=1e-12)
    assert np.all(rec[:, 10] == 0.0)
    # Body rates: at rest the specific force is -g along down and the rate the earth's.
    rest = rec[:, 0] < flight.config.start_tow_s + 50.0
    assert np.linalg.norm(rec[rest, 11:14], axis=1) == pytest.approx(9.81, abs=0.01)
    assert np.linalg.norm(rec[rest, 14:17], axis=1).mean() == pytest.approx(7.29e-5, rel=0.05)
    # smrmsg: one record per second, the solution's sigmas there.
    m = read_smrmsg_records(smrmsg)
    assert np.allclose(np.diff(m[:, 0]), 1.0) and m[0, 0] == flight.imu[0, 0]
    j = np.searchsorted(r.trajectory.time, m[:, 0])
    on_grid = np.isin(m[:, 0], r.trajectory.time)
    assert on_grid.sum() > 50
    sd = r.trajectory.sd[j[on_grid]]
    np.testing.assert_allclose(m[on_grid, 1:7], sd[:, 0:6], rtol=1e-12)
    np.testing.assert_allclose(m[on_grid, 7:10] * ARCMIN, sd[:, 6:9], rtol=1e-9)
    # read_sbet with the error file: a trajectory with sigmas.
    t = read_sbet(sbet, smrmsg)
    assert len(t) == n and t.sd is not None and t.sd.shape == (n, 9)


def test_process_writes_the_sbet_pair(flight, tmp_path):
    write_simulation(flight, tmp_path / "data", imu_format="npz", truth_rate_hz=1.0)
    cfg = tmp_path / "data" / "process.toml"
    # Ask for the other frames too.
    cfg.write_text(cfg.read_text().replace("frames = []", 'frames = ["ecef", "utm"]'))
    _, files = process_file(cfg, tmp_path / "out")
    names = {p.name for p in files}
    assert {"trajectory.sbet", "trajectory.smrmsg", "trajectory.csv"} <= names
    assert {"trajectory_ecef.csv", "trajectory_utm.csv", "trajectory.kml"} <= names
    t = read_sbet(tmp_path / "out" / "trajectory.sbet")
    assert len(t) == flight.imu.shape[0]
    assert not any(p.name.startswith(".") for p in (tmp_path / "out").iterdir())


def test_a_failed_run_leaves_no_sbet(flight, tmp_path):
    sbet = tmp_path / "t.sbet"
    # No rest at the end and a static alignment asked for: smoothing "on" refuses (the
    # forward pass ran and wrote), and nothing is left behind.
    cut = flight.imu[flight.imu[:, 0] < flight.imu[-1, 0] - 100.0]
    cfg = config(flight, smooth="on")
    cfg = cfg.model_copy(update={"alignment": AlignmentSection(mode="static")})
    with pytest.raises(Exception, match="rest"):
        run(cfg, cut, flight.gnss, sbet=sbet, smrmsg=tmp_path / "m")
    assert not sbet.exists() and not (tmp_path / "m").exists()


def test_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(1)
    n = 1000
    rec = rng.normal(size=(n, 17))
    rec[:, 0] = 1000.0 + np.cumsum(rng.uniform(0.001, 0.01, n))
    rec[:, 1] = rng.uniform(-1.5, 1.5, n)
    rec[:, 2] = rng.uniform(-3.1, 3.1, n)
    write_sbet(tmp_path / "a.sbet", rec)
    assert (tmp_path / "a.sbet").stat().st_size == n * 136
    np.testing.assert_array_equal(read_sbet_records(tmp_path / "a.sbet"), rec)
    m = np.abs(rng.normal(size=(n, 10)))
    m[:, 0] = rec[:, 0]
    write_smrmsg(tmp_path / "a.smrmsg", m)
    np.testing.assert_array_equal(read_smrmsg_records(tmp_path / "a.smrmsg"), m)
    # Through a Trajectory (wander angle 0): the navigation fields come back as they went.
    rec[:, 10:] = 0.0
    write_sbet(tmp_path / "a.sbet", rec)
    t = read_sbet(tmp_path / "a.sbet", tmp_path / "a.smrmsg")
    again = sbet_records(t)
    rec[:, 9] = np.angle(np.exp(1j * rec[:, 9]))
    np.testing.assert_allclose(again, rec, rtol=0, atol=1e-15)
    np.testing.assert_allclose(smrmsg_records(t), m, rtol=1e-12)


def test_wander_angle_rotates_the_velocity(tmp_path):
    rec = np.zeros((2, 17))
    rec[:, 0] = [0.0, 1.0]
    rec[:, 4] = 1.0  # along the wander x axis
    rec[:, 10] = np.pi / 2  # x axis points east
    write_sbet(tmp_path / "w.sbet", rec)
    t = read_sbet(tmp_path / "w.sbet")
    np.testing.assert_allclose(t.state[:, 4:6], [[0.0, 1.0], [0.0, 1.0]], atol=1e-15)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty SBET file"),
        (b"\0" * (136 * 3 + 40), "truncated SBET file"),
        (np.full((2, 17), np.nan).tobytes(), "non-finite value in record 1"),
        (np.array([[1.0] + [0.0] * 16, [0.5] + [0.0] * 16]).tobytes(), "time does not increase"),
        (np.array([[1.0, 45.0] + [0.0] * 15]).tobytes(), "out of range for radians"),
    ],
)
def test_bad_sbet_files_are_named(tmp_path, content, message):
    p = tmp_path / "bad.sbet"
    p.write_bytes(content)
    with pytest.raises(FileFormatError, match=message) as e:
        read_sbet(p)
    assert str(p) in str(e.value)


def test_smrmsg_of_a_trajectory_without_sigma_is_refused():
    t = Trajectory(state=np.zeros((1, 10)))
    with pytest.raises(ValueError, match="no standard deviations"):
        smrmsg_records(t)


def test_progress_is_reported_and_can_stop_the_run(flight, tmp_path):
    n = flight.imu.shape[0]
    # Passes one after the other: every 1 % of each, the reverse pass after the forward.
    calls: list[tuple[str, int, int]] = []
    cfg = config(flight, 10)
    sequential = cfg.model_copy(
        update={"filter": cfg.filter.model_copy(update={"concurrent_passes": False})}
    )
    run(sequential, flight.imu, flight.gnss, progress=lambda *a: calls.append(a))
    for stage in ("forward", "reverse"):
        done = [d for s, d, t in calls if s == stage]
        assert 99 <= len(done) <= 101 and done == sorted(done) and done[-1] == n
    assert [s for s, _, _ in calls].index("reverse") > [s for s, _, _ in calls].index("forward")
    # At once (the default): both passes reported as they go, each to its end.
    calls.clear()
    run(cfg, flight.imu, flight.gnss, progress=lambda *a: calls.append(a))
    for stage in ("forward", "reverse"):
        done = [d for s, d, t in calls if s == stage]
        assert len(done) >= 2 and done == sorted(done) and done[-1] == n
        assert all(t == n for s, _, t in calls)

    class StopError(Exception):
        pass

    def stop(stage, done, total):
        if stage == "reverse" and done > total // 2:
            raise StopError

    sbet = tmp_path / "t.sbet"
    with pytest.raises(StopError):
        run(config(flight, 10), flight.imu, flight.gnss, sbet=sbet, progress=stop)
    assert not sbet.exists()


def test_passes_at_once_equal_passes_one_after_the_other_bit_for_bit(flight, tmp_path):
    """Concurrent passes (the default), sequential passes, and concurrent passes with a
    store budget of 0.2 MB (nearly every stored pass state through the temporary file):
    the same SBET and smrmsg bytes and the same arrays."""
    base = config(flight, 7)

    def with_filter(**kw):
        return base.model_copy(update={"filter": base.filter.model_copy(update=kw)})

    runs = {
        "concurrent": base,
        "sequential": with_filter(concurrent_passes=False),
        "spilled": with_filter(store_memory_mb=0.2),
    }
    out = {}
    for name, cfg in runs.items():
        sbet, smrmsg = tmp_path / f"{name}.sbet", tmp_path / f"{name}.smrmsg"
        r = run(cfg, flight.imu, flight.gnss, sbet=sbet, smrmsg=smrmsg)
        assert r.smoothed
        assert (r.spilled_bytes > 0) == (name == "spilled"), (name, r.spilled_bytes)
        out[name] = (r, sbet.read_bytes(), smrmsg.read_bytes())
    ref, sbet_ref, smrmsg_ref = out["concurrent"]
    assert len(sbet_ref) == 136 * flight.imu.shape[0]
    for name in ("sequential", "spilled"):
        r, sbet, smrmsg = out[name]
        assert sbet == sbet_ref and smrmsg == smrmsg_ref, name
        for a, b in [
            (r.trajectory, ref.trajectory),
            (r.forward, ref.forward),
            (r.reverse, ref.reverse),
        ]:
            np.testing.assert_array_equal(a.state, b.state)
            np.testing.assert_array_equal(a.sd, b.sd)


def test_output_rate_sets_the_decimation(flight):
    from gnssins.config import OutputSection

    t = flight.imu[:, 0]  # 100 Hz
    assert OutputSection().decimation_for(t) == 10
    assert OutputSection(decimation=3).decimation_for(t) == 3
    assert OutputSection(rate_hz=25.0).decimation_for(t) == 4
    assert OutputSection(decimation=3, rate_hz=50.0).decimation_for(t) == 2
    assert OutputSection(rate_hz=1000.0).decimation_for(t) == 1
