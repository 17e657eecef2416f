"""The simulator from Python: GNSS noise statistics, lever arm, outages and outliers,
reproducibility, error-free records, and its files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gnssins import InputError, _core
from gnssins.run.deviation import state_deviation
from gnssins.sim import SimConfig, load_sim_config, simulate, write_simulation
from gnssins.units import DEG, DEG_PER_H, MICRO_G

from .conftest import SHORT


def neu_difference(lat, lon, h, lat_ref, lon_ref, h_ref):
    m, n = _core.radii(np.ascontiguousarray(lat_ref))
    return np.column_stack(
        [(lat - lat_ref) * (m + h_ref), (lon - lon_ref) * (n + h_ref) * np.cos(lat_ref), h - h_ref]
    )


def test_gnss_minus_truth_has_the_configured_noise(gnss_sim):
    g = gnss_sim.gnss
    t = gnss_sim.gnss_truth
    d = neu_difference(g.lat_rad, g.lon_rad, g.height_m, t[:, 0], t[:, 1], t[:, 2])
    n = d.shape[0]
    assert n > 11_000
    sd = d.std(axis=0)
    # The standard deviation of a sample std is sigma / sqrt(2 n): < 0.7 % here.
    assert sd[0] == pytest.approx(0.02, rel=0.03)
    assert sd[1] == pytest.approx(0.02, rel=0.03)
    assert sd[2] == pytest.approx(0.04, rel=0.03)
    assert np.all(np.abs(d.mean(axis=0)) < 4 * sd / np.sqrt(n))
    # Uncorrelated between axes.
    c = np.corrcoef(d.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 0.05)
    # The error reported per epoch is the one in the file.
    assert np.allclose(d, gnss_sim.gnss_error_neu, atol=1e-6)


def test_gnss_antenna_sits_at_the_lever_arm(short_sim):
    """Antenna truth minus IMU truth (interpolated to the GNSS time) is c_nb * lever arm."""
    truth = short_sim.truth.state
    g_t = short_sim.gnss.time_s
    ant = short_sim.gnss_truth
    imu_at_g = np.column_stack([np.interp(g_t, truth[:, 0], truth[:, k]) for k in range(10)])
    d = neu_difference(
        ant[:, 0], ant[:, 1], ant[:, 2], imu_at_g[:, 1], imu_at_g[:, 2], imu_at_g[:, 3]
    )
    lever = np.array(short_sim.config.lever_arm_m)
    r, p, y = imu_at_g[:, 7], imu_at_g[:, 8], imu_at_g[:, 9]
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    c_nb = np.array(
        [
            [cp * cy, -cr * sy + sr * sp * cy, sr * sy + cr * sp * cy],
            [cp * sy, cr * cy + sr * sp * sy, -sr * cy + cr * sp * sy],
            [-sp, sr * cp, cr * cp],
        ]
    ).transpose(2, 0, 1)
    ned = c_nb @ lever
    expected = np.column_stack([ned[:, 0], ned[:, 1], -ned[:, 2]])
    # Linear interpolation over 5 ms of the truth is good to ~1 mm in the turns.
    assert np.max(np.abs(d - expected)) < 2e-3
    # Antenna above the IMU: about 1.2 m higher at rest.
    assert d[0, 2] == pytest.approx(1.2, abs=0.05)


def test_outages_and_outliers():
    cfg = SimConfig(
        **SHORT,
        imu_rate_hz=100.0,
        outages_s=[(300.0, 360.0)],
        outlier_fraction=0.02,
        outlier_min_m=1.0,
        outlier_max_m=10.0,
        seed=3,
    )
    r = simulate(cfg)
    rel = r.gnss.time_s - cfg.start_tow_s
    assert not np.any((rel >= 300.0) & (rel <= 360.0))
    assert np.sum((rel > 290) & (rel < 300)) == 49  # 290.2 ... 299.8
    frac = r.gnss_outlier.mean()
    assert 0.01 < frac < 0.03
    size = np.linalg.norm(r.gnss_error_neu[r.gnss_outlier], axis=1)
    assert size.min() > 0.9 and size.max() < 10.2


def test_outages_added_afterwards_are_those_simulated():
    """SimResult.with_outages drops the epochs a simulation with the windows leaves out,
    and keeps every other epoch's noise and outlier to the bit."""
    base = dict(duration_s=400.0, rest_s=30.0, imu_rate_hz=50.0, outlier_fraction=0.02, seed=6)
    windows = [(100.0, 130.0), (200.2, 200.6)]
    a = simulate(SimConfig(**base)).with_outages(windows)
    b = simulate(SimConfig(**base, outages_s=windows))
    assert a.config == b.config
    assert len(a.gnss.time_s) == len(b.gnss.time_s) < 2000 - 150
    for x, y in [
        (a.gnss.time_s, b.gnss.time_s),
        (a.gnss.lat_rad, b.gnss.lat_rad),
        (a.gnss.lon_rad, b.gnss.lon_rad),
        (a.gnss.height_m, b.gnss.height_m),
        (a.gnss.sd_neu_m, b.gnss.sd_neu_m),
        (a.gnss_error_neu, b.gnss_error_neu),
        (a.gnss_outlier, b.gnss_outlier),
        (a.gnss_truth, b.gnss_truth),
        (a.imu, b.imu),
    ]:
        assert np.array_equal(x, y)


def test_same_seed_same_data_other_seed_other_data():
    base = dict(duration_s=400.0, rest_s=30.0, imu_rate_hz=50.0)
    a, b = simulate(SimConfig(**base, seed=4)), simulate(SimConfig(**base, seed=4))
    c = simulate(SimConfig(**base, seed=5))
    assert np.array_equal(a.imu, b.imu) and np.array_equal(a.gnss.lat_rad, b.gnss.lat_rad)
    assert not np.array_equal(a.imu, c.imu)
    assert np.array_equal(a.imu_exact, c.imu_exact)


def test_error_free_record_is_exact():
    r = simulate(SimConfig(duration_s=400.0, rest_s=30.0, imu_rate_hz=50.0, sensor_errors=False))
    assert np.array_equal(r.imu, r.imu_exact)
    assert np.all(r.accel_bias == 0) and np.all(r.gyro_drift == 0)


def test_sensor_errors_are_what_the_record_carries(short_sim):
    """imu - imu_exact over the rest period = bias * dt + white noise of the stated size."""
    cfg = short_sim.config
    dt = 1.0 / cfg.imu_rate_hz
    rest = short_sim.truth.time - short_sim.truth.time[0] < cfg.rest_s - 1
    dv_err = (short_sim.imu - short_sim.imu_exact)[rest, 4:7]
    noise = dv_err - short_sim.accel_bias[rest] * dt
    vrw = cfg.accel_vrw_mps_per_sqrt_h / 60.0
    assert noise.std(axis=0) == pytest.approx(np.full(3, vrw * np.sqrt(dt)), rel=0.05)
    # Turn-on biases of the configured size (3 axes: a loose check of order of magnitude).
    b = short_sim.turn_on["accel_bias_turn_on"] / MICRO_G
    assert np.all(np.abs(b) < 5 * cfg.accel_bias_sd_micro_g) and np.any(np.abs(b) > 1.0)
    g = short_sim.turn_on["gyro_bias"] / DEG_PER_H
    assert np.all(np.abs(g) < 5 * cfg.gyro_bias_sd_deg_per_h)


def test_truth_starts_at_rest_on_the_site(short_sim):
    s = short_sim.truth.state[0]
    cfg = short_sim.config
    assert s[1] == pytest.approx(cfg.lat_deg * DEG, abs=1e-12)
    assert s[3] == pytest.approx(cfg.height_m, abs=1e-9)
    assert np.all(s[4:7] == 0)
    assert s[9] == pytest.approx(cfg.initial_heading_deg * DEG)
    # The flight climbs to survey height.
    assert short_sim.truth.state[:, 3].max() == pytest.approx(cfg.height_m + cfg.survey_height_m)


def test_window_of_a_long_flight_matches_the_whole():
    """Simulating a window gives the same truth as the same epochs of the full flight."""
    base = dict(duration_s=900.0, rest_s=60.0, imu_rate_hz=100.0, sensor_errors=False)
    full = simulate(SimConfig(**base))
    part = simulate(SimConfig(**base, window_start_s=200.0, window_end_s=300.0))
    t = part.truth.time
    i0 = int(np.searchsorted(full.truth.time, t[0]))
    ref = full.truth.state[i0 : i0 + len(t)]
    assert np.array_equal(ref[:, 0], t)
    dev = state_deviation(part.truth.state, ref)
    assert np.max(np.abs(dev[:, :3])) < 1e-6
    assert np.max(np.abs(part.imu_exact - full.imu_exact[i0 : i0 + len(t)])) < 1e-12


def test_bad_parameters_are_refused():
    with pytest.raises(InputError, match="too short"):
        simulate(SimConfig(duration_s=100.0))
    with pytest.raises(InputError, match="imu_rate_hz"):
        simulate(SimConfig(**SHORT, imu_rate_hz=0.0))
    with pytest.raises(InputError, match="lat_deg"):
        simulate(SimConfig(**SHORT, lat_deg=95.0))
    with pytest.raises(InputError, match="outlier_fraction"):
        simulate(SimConfig(**SHORT, imu_rate_hz=10.0, outlier_fraction=1.5))
    with pytest.raises(InputError, match="unknown simulation parameter"):
        SimConfig.from_dict({"duraton_s": 5})


def test_written_files_reproduce_the_simulation(tmp_path):
    cfg = SimConfig(duration_s=400.0, rest_s=30.0, imu_rate_hz=50.0, seed=8)
    r = simulate(cfg)
    files = write_simulation(r, tmp_path / "sim", imu_format="both", truth_rate_hz=10.0)
    names = {f.name for f in files}
    assert {"imu.txt", "imu.npz", "gnss.pos", "gnss.txt", "truth.csv", "truth.npz"} <= names
    assert {"gnss_truth.csv", "simulation.json"} <= names
    meta = json.loads((tmp_path / "sim" / "simulation.json").read_text())
    assert meta["samples"] == r.imu.shape[0]
    again = simulate(load_sim_config(tmp_path / "sim" / "simulation.json"))
    assert np.array_equal(again.imu, r.imu)
    assert not list(tmp_path.glob(".sim.*")), "temporary folder left behind"
