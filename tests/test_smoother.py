"""The reverse pass and the smoothed (forward + reverse) solution on shorter simulated
flights: the reverse alignment after a short final rest, continuity at the measurement
epochs, ... (the acceptance on the default 2 h flight shares its simulations with the
forward filter's in test_filter.py)."""

from __future__ import annotations

import numpy as np

from gnssins import _core
from gnssins.run.process import run
from gnssins.sim import SimConfig, filter_config, simulate
from gnssins.units import MGON

from .test_filter import rms

DECIMATION = 10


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
