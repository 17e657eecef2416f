"""Mechanization through Python on the simulator's error-free data, and its bad input."""

from __future__ import annotations

import numpy as np
import pytest

from gnssins import InputError, mechanize
from gnssins.run.deviation import state_deviation
from gnssins.sim import SimConfig, simulate


@pytest.fixture(scope="module")
def exact():
    # Take-off, climb, first line and turn of the default flight, error-free, 200 Hz.
    return simulate(
        SimConfig(imu_rate_hz=200.0, window_start_s=560.0, window_end_s=1160.0, sensor_errors=False)
    )


def test_forward_and_backward_reach_truth(exact):
    truth = exact.truth.state
    fwd = mechanize(exact.imu_exact, truth[0])
    dev = state_deviation(fwd.state, truth)
    assert np.max(np.linalg.norm(dev[:, :3], axis=1)) < 0.02
    assert np.max(np.linalg.norm(dev[:, 3:6], axis=1)) < 1e-3
    assert np.max(np.abs(dev[:, 6:])) < 0.05
    bwd = mechanize(exact.imu_exact, truth[-1], backward=True)
    dev = state_deviation(bwd.state, truth)
    assert bwd.state[0, 0] == truth[0, 0]
    assert np.max(np.linalg.norm(dev[:, :3], axis=1)) < 0.02
    assert np.max(np.abs(dev[:, 6:])) < 0.05


def test_bad_imu_is_refused_with_the_index(exact):
    imu = exact.imu_exact[:100].copy()
    x0 = exact.truth.state[0]
    bad = imu.copy()
    bad[42, 5] = np.nan
    with pytest.raises(InputError, match="index 42 \\(dv_y\\)"):
        mechanize(bad, x0)
    bad = imu.copy()
    bad[17, 0] = bad[16, 0]
    with pytest.raises(InputError, match="time does not increase at index 17"):
        mechanize(bad, x0)
    with pytest.raises(InputError, match="shape \\(n, 7\\)"):
        mechanize(imu[:, :6], x0)
    with pytest.raises(InputError, match="10 finite values"):
        mechanize(imu, x0[:9])
    with pytest.raises(InputError, match="does not match the IMU epoch"):
        mechanize(imu, x0, backward=True)
    with pytest.raises(InputError, match="at least 2"):
        mechanize(imu[:1], x0)


def test_non_contiguous_input_is_accepted(exact):
    imu = np.asfortranarray(exact.imu_exact[:200])
    a = mechanize(imu, exact.truth.state[0])
    b = mechanize(np.ascontiguousarray(imu), exact.truth.state[0])
    assert np.array_equal(a.state, b.state)
