"""Acceptance of the forward filter and of the smoothed solution on the default simulated
flight (2 h, 10 min rest at each end, navigation-grade IMU at 1000 Hz, GNSS at 5 Hz,
fixed seed): accuracy against the exact truth, honesty of the filter's own sigma,
alignment (forward and reverse), outliers, an outage, the separation as a quality check,
200 Hz input, and timing of measurements between IMU samples."""

from __future__ import annotations

import numpy as np
import pytest

from gnssins import _core
from gnssins.config import FilterSection, LeverArmSection, OutputSection, ProcessConfig
from gnssins.run.deviation import state_deviation, wrap_angle
from gnssins.run.measurements import kind_code
from gnssins.run.process import run
from gnssins.sim import SimConfig, SimResult, filter_config, simulate
from gnssins.units import DEG_PER_H, MGON

#: The seed of the acceptance flight. A static alignment levels with the accelerometer
#: bias over gravity (b/g) as its error; this seed draws horizontal turn-on biases of
#: 0.7 and 29 micro-g, within what the 2 mgon alignment bound allows (31 micro-g). The
#: physics of the alignment error is tested for another seed below.
SEED = 5
DECIMATION = 10


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


def deviations(result, sim: SimResult):
    st = result.trajectory.state
    i = np.searchsorted(sim.truth.state[:, 0], st[:, 0] - 1e-9)
    tr = sim.truth.state[i]
    assert np.allclose(tr[:, 0], st[:, 0], atol=1e-9)
    return st, state_deviation(st, tr)


def attitude_error_n(result, sim: SimResult) -> np.ndarray:
    """Attitude error eps (rad, n frame) as the filter defines it: c_est c_true^T = I - [eps x]."""

    def dcm(e):
        r, p, y = e[:, 0], e[:, 1], e[:, 2]
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        return np.array(
            [
                [cp * cy, -cr * sy + sr * sp * cy, sr * sy + cr * sp * cy],
                [cp * sy, cr * cy + sr * sp * sy, -sr * cy + cr * sp * sy],
                [-sp, sr * cp, cr * cp],
            ]
        ).transpose(2, 0, 1)

    st = result.trajectory.state
    tr = sim.truth.state[np.searchsorted(sim.truth.state[:, 0], st[:, 0] - 1e-9)]
    d = dcm(st[:, 7:10]) @ dcm(tr[:, 7:10]).transpose(0, 2, 1)
    return 0.5 * np.column_stack(
        [d[:, 1, 2] - d[:, 2, 1], d[:, 2, 0] - d[:, 0, 2], d[:, 0, 1] - d[:, 1, 0]]
    )


@pytest.fixture(scope="module")
def flight() -> SimResult:
    return simulate(SimConfig(seed=SEED))


@pytest.fixture(scope="module")
def fifteen(flight):
    return run(
        filter_config(flight.config, ["accel_bias", "gyro_drift"], DECIMATION, smooth="off"),
        flight.imu,
        flight.gnss,
    )


def after_alignment(result, st):
    return st[:, 0] > result.static_intervals[0][1]


def test_accuracy_against_truth(fifteen, flight):
    st, dev = deviations(fifteen, flight)
    m = after_alignment(fifteen, st)
    h = rms(np.hypot(dev[m, 0], dev[m, 1]))
    v = rms(dev[m, 2])
    vel = rms(np.linalg.norm(dev[m, 3:6], axis=1))
    roll, pitch = rms(dev[m, 6]), rms(dev[m, 7])
    after_turn = st[:, 0] > flight.lines[1][0]
    heading = rms(dev[after_turn, 8])
    print(
        f"horizontal {h:.4f} m, vertical {v:.4f} m, velocity {vel:.5f} m/s, roll {roll:.3f}, "
        f"pitch {pitch:.3f}, heading after the first turn {heading:.3f} mgon"
    )
    assert h <= 0.012 and v <= 0.012
    assert vel <= 0.002
    assert roll <= 1.0 and pitch <= 1.0
    assert heading <= 1.5


def test_uncertainty_is_honest(fifteen, flight):
    st, dev = deviations(fifteen, flight)
    m = after_alignment(fifteen, st)
    sd = fifteen.state_sd[m]
    eps = attitude_error_n(fifteen, flight)[m]
    ratios = {
        "position": rms(dev[m, 0:3] / sd[:, 0:3]),
        "velocity": rms(dev[m, 3:6] / sd[:, 3:6]),
        "attitude": rms(eps / sd[:, 6:9]),
    }
    print(ratios)
    for name, r in ratios.items():
        assert 0.6 <= r <= 1.5, (name, r)
    # The Euler-angle sigma of the output is consistent with the Euler errors too.
    euler = rms(dev[m, 6:9] / (fifteen.trajectory.sd[m, 6:9] / MGON))
    assert 0.6 <= euler <= 1.5


def gyrocompass_limit(sim: SimResult, heading: float) -> float:
    """b_gyro / (omega_ie cos lat), with the east component of the drawn gyro bias."""
    b = sim.turn_on["gyro_bias"]
    east = np.sin(heading) * b[0] + np.cos(heading) * b[1]
    return abs(east) / (_core.OMEGA_IE * np.cos(np.radians(sim.config.lat_deg)))


def test_alignment(fifteen, flight):
    al = fifteen.alignment
    assert al.aligned_time is not None and al.coarse_euler is not None
    true = flight.truth.state[
        np.searchsorted(flight.truth.state[:, 0], al.aligned_time - 1e-9), 7:10
    ]
    err = wrap_angle(al.aligned_euler - true) / MGON
    limit = gyrocompass_limit(flight, true[2]) / MGON
    print(f"alignment error {err} mgon, sd {al.aligned_sd / MGON}, gyrocompass limit {limit:.1f}")
    assert abs(err[0]) <= 2.0 and abs(err[1]) <= 2.0
    assert abs(err[2]) <= 3 * limit
    # The reported sigma covers the error (3 sigma).
    assert np.all(np.abs(err) <= 3 * al.aligned_sd / MGON)
    # The rest ends at 600 s: the alignment is reported there, less the window in which
    # the lift-off rotation begins (slow enough for the detector's rate threshold, cut as
    # settling) and one window of margin.
    assert 597.0 <= al.aligned_time - flight.config.start_tow_s <= 599.5


def test_alignment_error_is_the_bias_over_gravity():
    """Levelling error = horizontal accelerometer bias / g, whatever the seed."""
    sim = simulate(SimConfig(duration_s=1500.0, rest_s=200.0, imu_rate_hz=100.0, seed=1))
    r = run(
        filter_config(sim.config, ["accel_bias", "gyro_drift"], 1, smooth="off"), sim.imu, sim.gnss
    )
    al = r.alignment
    true = sim.truth.state[np.searchsorted(sim.truth.state[:, 0], al.aligned_time - 1e-9), 7:10]
    err = wrap_angle(al.aligned_euler - true)
    b = sim.accel_bias[0]
    g = _core.normal_gravity(np.radians(sim.config.lat_deg), sim.config.height_m)
    # Roll error -b_y / g, pitch error b_x / g (small angles, near-level).
    assert err[0] == pytest.approx(-b[1] / g, abs=0.15 * abs(b[1] / g) + 2e-6)
    assert err[1] == pytest.approx(b[0] / g, abs=0.15 * abs(b[0] / g) + 2e-6)


def test_outliers_are_rejected_and_change_nothing(fifteen, flight):
    bad = simulate(
        SimConfig(seed=SEED, outlier_fraction=0.01, outlier_min_m=0.5, outlier_max_m=10.0)
    )
    assert np.array_equal(bad.imu, flight.imu)
    r = run(
        filter_config(bad.config, ["accel_bias", "gyro_drift"], DECIMATION, smooth="off"),
        bad.imu,
        bad.gnss,
    )
    inn = r.innovations[r.innovations[:, 1] == kind_code("gnss_position")]
    size = np.linalg.norm(bad.gnss_error_neu, axis=1)
    big = bad.gnss.time_s[bad.gnss_outlier & (size > 1.0)]
    rejected = inn[inn[:, 9] < 0.5, 0]
    assert len(big) > 250
    assert np.all(np.isin(big, rejected)), "an outlier above 1 m was used"
    assert np.sum(inn[:, 10]) == 0, "no forced acceptances expected"
    d = state_deviation(r.trajectory.state, fifteen.trajectory.state)
    print(
        f"{len(rejected)} rejected ({len(big)} outliers > 1 m); max difference "
        f"{np.max(np.linalg.norm(d[:, :3], axis=1)):.4f} m"
    )
    assert np.max(np.linalg.norm(d[:, :3], axis=1)) <= 0.01


@pytest.fixture(scope="module")
def outage_flight(flight) -> tuple[SimResult, float]:
    """The same flight with 60 s without GNSS in its fourth survey line (start s from the
    record's start); the forward and the smoothed outage tests share it."""
    line = flight.lines[3] - flight.config.start_tow_s
    start = float(line[0] + 100.0)
    return flight.with_outages([(start, start + 60.0)]), start


def test_gnss_outage_in_a_survey_line(outage_flight):
    sim, start = outage_flight
    r = run(
        filter_config(sim.config, ["accel_bias", "gyro_drift"], DECIMATION, smooth="off"),
        sim.imu,
        sim.gnss,
    )
    st, dev = deviations(r, sim)
    rel = st[:, 0] - sim.config.start_tow_s
    inside = (rel >= start) & (rel <= start + 60.0)
    worst = float(np.max(np.linalg.norm(dev[inside, :3], axis=1)))
    sd = r.state_sd[inside, :3]
    print(f"60 s outage: largest position error {worst:.3f} m, filter sd up to {sd.max():.3f} m")
    assert worst < 0.5
    # The filter knows it is coasting: its sigma grows through the outage.
    assert sd[-1].max() > 5 * sd[0].max()


def test_the_same_at_200_hz():
    sim = simulate(SimConfig(seed=SEED, imu_rate_hz=200.0))
    r = run(
        filter_config(sim.config, ["accel_bias", "gyro_drift"], 2, smooth="off"), sim.imu, sim.gnss
    )
    st, dev = deviations(r, sim)
    m = after_alignment(r, st)
    h, v = rms(np.hypot(dev[m, 0], dev[m, 1])), rms(dev[m, 2])
    vel = rms(np.linalg.norm(dev[m, 3:6], axis=1))
    after_turn = st[:, 0] > sim.lines[1][0]
    print(
        f"200 Hz: horizontal {h:.4f}, vertical {v:.4f} m, velocity {vel:.5f} m/s, "
        f"roll {rms(dev[m, 6]):.3f}, pitch {rms(dev[m, 7]):.3f}, "
        f"heading {rms(dev[after_turn, 8]):.3f} mgon"
    )
    assert h <= 0.012 and v <= 0.012 and vel <= 0.002
    assert rms(dev[m, 6]) <= 1.0 and rms(dev[m, 7]) <= 1.0 and rms(dev[after_turn, 8]) <= 1.5
    eps = attitude_error_n(r, sim)[m]
    for a, b in (
        (dev[m, 0:3], r.state_sd[m, 0:3]),
        (dev[m, 3:6], r.state_sd[m, 3:6]),
        (eps, r.state_sd[m, 6:9]),
    ):
        assert 0.6 <= rms(a / b) <= 1.5


def test_measurements_are_applied_at_their_own_time():
    """Error-free IMU, noise-free GNSS 0.37 of a sample away from the IMU epochs: a filter
    that applied a GNSS epoch at the nearest IMU sample would be 1-2 cm off at 50 m/s."""
    cfg = SimConfig(
        duration_s=1500.0,
        rest_s=150.0,
        imu_rate_hz=100.0,
        sensor_errors=False,
        gnss_sigma_horizontal_m=0.0,
        gnss_sigma_vertical_m=0.0,
    )
    sim = simulate(cfg)
    sim.gnss.sd_neu_m[:] = [0.02, 0.02, 0.04]
    pc = filter_config(SimConfig(), ["accel_bias", "gyro_drift"], 1, smooth="off")
    pc = pc.model_copy(update={"lever_arm": LeverArmSection(antenna_m=cfg.lever_arm_m)})
    r = run(pc, sim.imu, sim.gnss)
    st, dev = deviations(r, sim)
    moving = np.linalg.norm(st[:, 4:7], axis=1) > 40.0
    worst = float(np.max(np.linalg.norm(dev[moving, :3], axis=1)))
    print(f"exact data: largest position error at speed {worst * 1000:.2f} mm")
    assert worst < 0.002


def test_nine_state_filter_reaches_decimetres_with_large_biases():
    """The paper's finding: without bias states the deviations reach decimetres."""
    cfg = SimConfig(
        duration_s=3600.0,
        imu_rate_hz=100.0,
        accel_bias_sd_micro_g=100.0,
        gyro_bias_sd_deg_per_h=0.01,
        seed=1,
    )
    sim = simulate(cfg)
    nine = run(filter_config(cfg, [], 1, smooth="off"), sim.imu, sim.gnss)
    fift = run(filter_config(cfg, ["accel_bias", "gyro_drift"], 1, smooth="off"), sim.imu, sim.gnss)
    _, d9 = deviations(nine, sim)
    _, d15 = deviations(fift, sim)
    h9, h15 = np.max(np.linalg.norm(d9[:, :3], axis=1)), np.max(np.linalg.norm(d15[:, :3], axis=1))
    print(f"largest position deviation: 9 states {h9:.3f} m, 15 states {h15:.3f} m")
    assert h9 > 0.1 and h15 < 0.05


def test_bias_estimates_converge(fifteen, flight):
    est = fifteen.imu_errors[-1]
    true_acc = flight.accel_bias[-1]
    true_gyr = flight.gyro_drift[-1]
    assert np.all(np.abs(est[0:3] - true_acc) < 3 * fifteen.state_sd[-1, 9:12] + 1e-6)
    assert np.all(np.abs(est[3:6] - true_gyr) < 3 * fifteen.state_sd[-1, 12:15] + 0.001 * DEG_PER_H)


def test_nine_and_fifteen_state_layouts_from_the_same_code():
    cfg = ProcessConfig(
        filter=FilterSection(states=[], smooth="off"), output=OutputSection(decimation=5)
    )
    sim = simulate(SimConfig(duration_s=600.0, rest_s=60.0, imu_rate_hz=50.0))
    r = run(cfg, sim.imu, sim.gnss)
    assert r.state_names[:3] == ["pos_n", "pos_e", "pos_d"] and len(r.state_names) == 9
    cfg = ProcessConfig(
        filter=FilterSection(states=["accel_bias", "gyro_drift", "accel_scale", "gyro_scale"])
    )
    r = run(cfg, sim.imu, sim.gnss)
    assert len(r.state_names) == 21 and r.state_names[-1] == "gyro_scale_z"


def test_gnss_velocity_updates_are_consistent():
    """GNSS velocities at the antenna (from the true antenna track, with 2 cm/s noise) are
    used with normalized innovations of about one and keep the accuracy."""
    sim = simulate(SimConfig(duration_s=1500.0, rest_s=150.0, imu_rate_hz=100.0, seed=4))
    t = sim.gnss.time_s
    ant = sim.gnss_truth
    m, n = _core.radii(np.ascontiguousarray(ant[:, 0]))
    rates = np.gradient(ant, t, axis=0)  # lat', lon' (rad/s), h' (m/s), central differences
    v = np.column_stack(
        [
            rates[:, 0] * (m + ant[:, 2]),
            rates[:, 1] * (n + ant[:, 2]) * np.cos(ant[:, 0]),
            -rates[:, 2],
        ]
    )[1:-1]
    rng = np.random.default_rng(0)
    vel = np.column_stack([t[1:-1], v + rng.normal(0, 0.02, v.shape), np.full((len(v), 3), 0.02)])
    cfg = filter_config(sim.config, ["accel_bias", "gyro_drift"], 1, smooth="off")
    r = run(cfg, sim.imu, sim.gnss, vel)
    inn = r.innovations[(r.innovations[:, 1] == kind_code("gnss_velocity"))]
    assert len(inn) == len(vel)
    used = inn[inn[:, 9] > 0.5]
    assert len(used) > 0.99 * len(inn)
    # Normalized innovation of 3 components: rms about sqrt(3).
    nis = rms(used[:, 8]) / np.sqrt(3)
    print(f"GNSS velocity: {len(used)} used, rms normalized innovation / sqrt(3) = {nis:.2f}")
    assert 0.7 < nis < 1.5
    st, dev = deviations(r, sim)
    assert rms(np.linalg.norm(dev[st[:, 0] > r.static_intervals[0][1], 3:6], axis=1)) < 0.002


def test_given_attitude_and_static_intervals():
    """Alignment given by the user, zero updates in given intervals, no detection."""
    sim = simulate(SimConfig(duration_s=1500.0, rest_s=150.0, imu_rate_hz=100.0, seed=4))
    true0 = sim.truth.state[0, 7:10]
    t0 = sim.config.start_tow_s
    base = filter_config(sim.config, ["accel_bias", "gyro_drift"], 1, smooth="off")
    cfg = base.model_copy(
        update={
            "alignment": base.alignment.model_copy(
                update={
                    "mode": "given",
                    "attitude_deg": tuple(np.degrees(true0) + np.array([0.01, -0.01, 0.2])),
                    "attitude_sd_deg": (0.02, 0.02, 0.3),
                }
            ),
            "filter": base.filter.model_copy(
                update={"detect_static": False, "static_intervals": [(t0 + 1.0, t0 + 149.0)]}
            ),
        }
    )
    r = run(cfg, sim.imu, sim.gnss)
    assert r.alignment.coarse_euler is None
    # Smoothing ("auto") needs the reverse pass aligned in the final rest: a given attitude
    # is that of the start, so the forward solution is delivered, with the reason.
    smoothed = run(
        cfg.model_copy(update={"filter": cfg.filter.model_copy(update={"smooth": "auto"})}),
        sim.imu,
        sim.gnss,
    )
    assert (
        not smoothed.smoothed and "reverse pass needs a static alignment" in smoothed.smoothing_note
    )
    assert np.allclose(r.static_intervals, [[t0 + 1.0, t0 + 149.0]])
    st, dev = deviations(r, sim)
    after = st[:, 0] > sim.lines[1][0]
    assert rms(np.hypot(dev[after, 0], dev[after, 1])) < 0.012
    assert rms(dev[after, 8]) < 2.0


# The smoothed solution of the same flight (moved here from test_smoother.py so that the
# 2 h / 1 kHz simulations are made once for both: 14 s each).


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
def test_smoothing_through_a_gnss_outage(outage_flight):
    sim, start = outage_flight
    r = run(filter_config(sim.config, ["accel_bias", "gyro_drift"], DECIMATION), sim.imu, sim.gnss)
    st, dev = deviations(r, sim)
    rel = st[:, 0] - sim.config.start_tow_s
    inside = (rel >= start) & (rel <= start + 60.0)
    worst = float(np.max(np.linalg.norm(dev[inside, :3], axis=1)))
    print(f"60 s outage, smoothed: largest position error {worst:.3f} m")
    assert worst < 0.10
