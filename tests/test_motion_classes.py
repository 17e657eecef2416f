"""The simulator's motion classes beyond the helicopter and the car (docs/simulator.md):
a hand-held walk (MEMS at 166 Hz, the step's bounce and sway, the hand's swing and
tremor, stops, tight turns) and a multicopter (MEMS at 200 Hz, hovers, yaws on the spot,
climbs, 10 m/s lines), each processed with its true error model: the baseline of the
test matrix that tuning from a wrong model is measured against."""

from __future__ import annotations

import numpy as np
import pytest

from gnssins.commands.cli import SIM_VEHICLES
from gnssins.run.measurements import kind_code
from gnssins.run.process import run
from gnssins.sim import VEHICLES, SimConfig, SimResult, filter_config, simulate

from .test_filter import attitude_error_n, deviations, rms

CLASSES = ("pedestrian", "multicopter")


def test_the_command_line_offers_every_vehicle():
    assert SIM_VEHICLES == VEHICLES


@pytest.fixture(scope="module", params=CLASSES)
def true_model_run(request) -> tuple[str, SimResult, object]:
    sim = simulate(SimConfig.for_vehicle(request.param, seed=11))
    cfg = filter_config(sim.config, ["accel_bias", "gyro_drift"], 1, smooth="auto")
    return request.param, sim, run(cfg, sim.imu, sim.gnss)


def test_each_class_is_what_it_says(true_model_run):
    vehicle, sim, _ = true_model_run
    st = sim.truth.state
    speed = np.hypot(st[:, 4], st[:, 5])
    up = st[:, 3] - st[0, 3]
    moving = speed > 0.5
    if vehicle == "pedestrian":
        assert sim.config.imu_rate_hz == 166.0 and speed.max() < 1.4
        # Stops inside the walk, and the step's vertical acceleration while walking.
        walk = (st[:, 0] > sim.lines[0, 0]) & (st[:, 0] < sim.lines[-1, 1])
        assert np.any(walk & (speed < 0.01))
        f = np.diff(st[:, 6]) * sim.config.imu_rate_hz  # d(v_down)/dt
        assert np.percentile(np.abs(f[moving[1:]]), 99) > 2.0
        assert np.abs(up).max() < 0.03
    else:
        assert sim.config.imu_rate_hz == 200.0 and 9.9 < speed.max() <= 10.0 + 1e-9
        # Hovering aloft (standing still 40 m up) and climbing between its lines.
        assert np.any((speed < 0.01) & (up > 35.0))
        assert up.max() == pytest.approx(50.0, abs=0.01)


def test_each_class_with_its_true_model_uses_all_gnss_with_honest_sigmas(true_model_run):
    vehicle, sim, r = true_model_run
    assert r.smoothed
    code = kind_code("gnss_position")
    for inn in (r.innovations, r.reverse_innovations):
        g = inn[inn[:, 1] == code]
        assert np.mean(g[:, 9] > 0.5) >= 0.99, vehicle
    st, dev = deviations(r, sim)
    m = st[:, 0] > (r.alignment.aligned_time or st[0, 0]) + 30.0
    sd = r.state_sd[m]
    horizontal = rms(np.hypot(dev[m, 0], dev[m, 1]))
    ratios = {
        "position": rms(dev[m, 0:3] / sd[:, 0:3]),
        "velocity": rms(dev[m, 3:6] / sd[:, 3:6]),
        "attitude": rms(attitude_error_n(r, sim)[m] / sd[:, 6:9]),
    }
    print(vehicle, f"horizontal {horizontal:.4f} m", ratios)
    assert horizontal <= 0.01
    for name, x in ratios.items():
        assert 0.6 <= x <= 1.4, (vehicle, name, x)
