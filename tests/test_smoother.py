"""Acceptance of the reverse pass and the smoothed (forward + reverse) solution on the
default simulated flight, over the whole flight: accuracy, honesty, an outage, the
separation as a quality check, continuity at the measurement epochs."""

from __future__ import annotations

import numpy as np
import pytest

from gnssins import _core
from gnssins.run.deviation import state_deviation
from gnssins.run.process import run
from gnssins.sim import SimConfig, SimResult, filter_config, simulate
from gnssins.units import MGON

from .test_filter import SEED, attitude_error_n, deviations, rms

DECIMATION = 10


@pytest.fixture(scope="module")
def flight() -> SimResult:
    return simulate(SimConfig(seed=SEED))


@pytest.fixture(scope="module")
def smoothed(flight):
    r = run(
        filter_config(flight.config, ["accel_bias", "gyro_drift"], DECIMATION),
        flight.imu,
        flight.gnss,
    )
    assert r.smoothed and r.reverse is not None
    return r


def whole_flight_stats(traj, sim):
    st = traj.state
    tr = sim.truth.state[np.searchsorted(sim.truth.state[:, 0], st[:, 0] - 1e-9)]
    d = state_deviation(st, tr)
    return {
        "horizontal": rms(np.hypot(d[:, 0], d[:, 1])),
        "vertical": rms(d[:, 2]),
        "roll": rms(d[:, 6]),
        "pitch": rms(d[:, 7]),
        "heading": rms(d[:, 8]),
    }


@pytest.mark.long(25)
def test_smoothed_accuracy_over_the_whole_flight(smoothed, flight):
    s = whole_flight_stats(smoothed.trajectory, flight)
    f = whole_flight_stats(smoothed.forward, flight)
    print("smoothed", s, "\nforward ", f)
    assert s["horizontal"] <= 0.006 and s["vertical"] <= 0.006
    assert s["roll"] <= 0.4 and s["pitch"] <= 0.4 and s["heading"] <= 0.6
    for k in s:
        assert s[k] * 1.5 <= f[k], k


def test_smoothed_uncertainty_is_honest(smoothed, flight):
    _, dev = deviations(smoothed, flight)
    sd = smoothed.state_sd
    eps = attitude_error_n(smoothed, flight)
    ratios = {
        "position": rms(dev[:, 0:3] / sd[:, 0:3]),
        "velocity": rms(dev[:, 3:6] / sd[:, 3:6]),
        "attitude": rms(eps / sd[:, 6:9]),
        "euler": rms(dev[:, 6:9] / (smoothed.trajectory.sd[:, 6:9] / MGON)),
    }
    print(ratios)
    for name, v in ratios.items():
        assert 0.6 <= v <= 1.5, (name, v)


def test_reverse_pass_aligns_in_the_final_rest(smoothed, flight):
    ra = smoothed.reverse_alignment
    assert ra is not None and ra.aligned_time is not None
    end = flight.config.start_tow_s + flight.config.duration_s
    assert end - ra.aligned_time == pytest.approx(600.0, abs=15.0)
    true = flight.truth.state[
        np.searchsorted(flight.truth.state[:, 0], ra.aligned_time - 1e-9), 7:10
    ]
    err = (ra.aligned_euler - true + np.pi) % (2 * np.pi) - np.pi
    assert np.all(np.abs(err) <= 3 * ra.aligned_sd)


def test_a_short_final_rest_after_settling_aligns_the_reverse_pass():
    """The simulated helicopter is still rotating into its parked attitude for a few
    seconds after it has stopped; with a 100 s rest that rotation, if left in the
    alignment interval, turned the reverse gyrocompass heading by about 1 gon (15 sigma).
    The detector cuts the settling windows: both alignments within 3 sigma, and the
    separation within its sigma over the whole record."""
    sim = simulate(SimConfig(duration_s=900.0, rest_s=100.0, imu_rate_hz=100.0, seed=3))
    r = run(filter_config(sim.config, ["accel_bias", "gyro_drift"], DECIMATION), sim.imu, sim.gnss)
    assert r.reverse is not None and r.reverse_alignment is not None
    t = sim.truth.state
    for al in (r.alignment, r.reverse_alignment):
        assert al.aligned_time is not None and al.aligned_euler is not None
        true = t[np.searchsorted(t[:, 0], al.aligned_time - 1e-9), 7:10]
        err = (al.aligned_euler - true + np.pi) % (2 * np.pi) - np.pi
        print(err / MGON, al.aligned_sd / MGON)
        assert np.all(np.abs(err) <= 3 * al.aligned_sd)
    sep = r.separation()
    assert sep is not None and r.forward.sd is not None and r.reverse.sd is not None
    spread = np.hypot(r.forward.sd[:, 8], r.reverse.sd[:, 8]) / MGON
    print("heading separation / sigma", rms(sep[:, 8] / spread))
    assert rms(sep[:, 8] / spread) <= 1.5


def test_separation_bounds_the_error(smoothed, flight):
    """The smoothed error is at most half the forward-minus-reverse separation (RMS):
    P_s = P_f P_b / (P_f + P_b) <= (P_f + P_b) / 4 = var(separation) / 4."""
    sep = smoothed.separation()
    assert sep is not None
    _, dev = deviations(smoothed, flight)
    for k in (0, 1, 2, 6, 7, 8):
        print(k, rms(dev[:, k]), rms(sep[:, k]) / 2)
        assert rms(dev[:, k]) <= 0.6 * rms(sep[:, k]), k


@pytest.mark.long(24)
def test_smoothing_through_a_gnss_outage(flight):
    line = flight.lines[3] - flight.config.start_tow_s
    start = line[0] + 100.0
    sim = simulate(SimConfig(seed=SEED, outages_s=[(start, start + 60.0)]))
    r = run(filter_config(sim.config, ["accel_bias", "gyro_drift"], DECIMATION), sim.imu, sim.gnss)
    st, dev = deviations(r, sim)
    rel = st[:, 0] - sim.config.start_tow_s
    inside = (rel >= start) & (rel <= start + 60.0)
    worst = float(np.max(np.linalg.norm(dev[inside, :3], axis=1)))
    print(f"60 s outage, smoothed: largest position error {worst:.3f} m")
    assert worst < 0.10


def test_no_steps_at_measurement_epochs():
    """Second differences of the smoothed position at the IMU epochs around a GNSS update
    look like those in between; the forward solution's do not (its updates are steps)."""
    sim = simulate(SimConfig(duration_s=1500.0, rest_s=150.0, imu_rate_hz=100.0, seed=2))
    r = run(filter_config(sim.config, ["accel_bias", "gyro_drift"], 1), sim.imu, sim.gnss)

    def second_differences(traj):
        st = traj.state
        m, n = _core.radii(np.ascontiguousarray(st[:, 1]))
        p = np.column_stack(
            [st[:, 1] * (m + st[:, 3]), st[:, 2] * (n + st[:, 3]) * np.cos(st[:, 1]), st[:, 3]]
        )
        return np.linalg.norm(p[2:] - 2 * p[1:-1] + p[:-2], axis=1), st[1:-1, 0]

    for traj, expect_steps in ((r.trajectory, False), (r.forward, True)):
        d2, t = second_differences(traj)
        moving = np.linalg.norm(traj.state[1:-1, 4:7], axis=1) > 10.0
        # The IMU epoch just after each GNSS epoch.
        after = np.zeros(len(t), bool)
        after[np.clip(np.searchsorted(t, sim.gnss.time_s), 0, len(t) - 1)] = True
        at, between = rms(d2[after & moving]), rms(d2[~after & moving])
        print("steps" if expect_steps else "smooth", at, between)
        if expect_steps:
            assert at > 3 * between
        else:
            assert at < 1.5 * between
