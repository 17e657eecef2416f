"""The simulator's motion classes beyond the helicopter and the car (docs/simulator.md):
a hand-held walk (MEMS at 166 Hz, the step's bounce and sway, the hand's swing and
tremor, stops, tight turns), a multicopter (MEMS at 200 Hz, hovers, yaws on the spot,
climbs, 10 m/s lines) and a fixed wing (tactical at 200 Hz, a take-off roll, climb,
60 m/s lines 500 m up, approach, roll-out), each processed with its true error model:
the baseline of the test matrix that tuning from a wrong model is measured against."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gnssins.commands.cli import SIM_VEHICLES
from gnssins.commands.init import write_template
from gnssins.config import IMU_PROFILES, load_config
from gnssins.io.imu import mounting_matrix
from gnssins.run.kinematics import (
    _allan_1s,
    _band_white,
    _periodograms,
    cadence,
    classify,
    kinematics,
    windows,
)
from gnssins.run.measurements import kind_code
from gnssins.run.process import own_window_notes, process_file, run
from gnssins.sim import (
    VEHICLE_GRADE,
    VEHICLES,
    SimConfig,
    SimResult,
    filter_config,
    simulate,
    write_simulation,
)
from gnssins.sim.logger import LAYOUT
from gnssins.tuning.tune import tune, write_tuned

from .test_filter import attitude_error_n, deviations, rms
from .truth import against_truth

CLASSES = ("pedestrian", "multicopter", "fixed-wing")
ROOT = Path(__file__).resolve().parents[1]
CAR = ROOT.parent / "shared" / "data" / "real" / "rtklibexplorer-drive0708"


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
    elif vehicle == "fixed-wing":
        # On its wheels at the start (the take-off roll), then at 60 m/s 500 m up; the
        # lowest speed aloft is the lift-off's.
        assert sim.config.imu_rate_hz == 200.0 and 59.9 < speed.max() <= 60.0 + 1e-9
        roll = moving & (np.abs(up) < 1e-6) & (st[:, 0] < sim.lines[0, 0])
        assert np.any(roll & (speed > 25.0))
        assert up.max() == pytest.approx(500.0, abs=0.01)
        assert speed[up > 1.0].min() >= 30.0 - 1e-6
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


@pytest.mark.parametrize(
    "vehicle", ["pedestrian", "multicopter", "car", "helicopter", "fixed-wing"]
)
def test_steps_tell_a_walker_from_the_other_classes(vehicle):
    """The motion class "on foot" from the specific force's cadence while moving (the
    GNSS says when): the walk's steps at 1.9 Hz, none in the others."""
    fields = {"duration_s": 900.0, "rest_s": 60.0, "imu_rate_hz": 100.0}
    sim = simulate(
        SimConfig.for_vehicle(vehicle, seed=2, **(fields if vehicle == "helicopter" else {}))
    )
    c = cadence(sim.imu, kinematics(sim.gnss, None))
    assert c is not None
    print(vehicle, c.evidence())
    assert c.on_foot == (vehicle == "pedestrian")
    if c.on_foot:
        assert c.step_hz == pytest.approx(1.9, abs=0.15) and c.peak_share > 0.9


def test_tune_finds_the_rests_of_a_multicopter_at_5_hz():
    """The rests by the GNSS velocity (tune's rest-based parts): every component within
    0.05 m/s and three of its sigmas, as the core's detector asks. The multicopter's
    30 s rests at each end, GNSS at 5 Hz with 2 / 4 cm (the vertical speed twice as
    noisy): the 3-D speed against the horizontal speed's sigma found 9 rest windows of
    1 s, no rest of 5 s; now most of each rest is found, and no window in flight."""
    sim = simulate(SimConfig.for_vehicle("multicopter", seed=7))
    win = windows(sim.imu, 1.0)
    rest, moving = classify(win, kinematics(sim.gnss, None))
    mid = 0.5 * (win.start + win.end) - sim.imu[0, 0]
    rests = (mid < sim.config.rest_s) | (mid > sim.config.duration_s - sim.config.rest_s)
    print(rest.sum(), "rest windows,", rest[rests].mean(), "of the rests'")
    # Measured 50 of the 60 rest windows (0.83); the settling at either end of a rest
    # and the GNSS windows at the record's ends take the others.
    assert rest[rests].mean() >= 0.75
    assert not np.any(rest & ~rests & (mid > 5.0))
    assert moving[~rests].mean() > 0.7


@pytest.mark.skipif(not CAR.is_dir(), reason="shared real data not present")
def test_the_real_car_does_not_walk():
    """The real car's body bounces on its springs at 1-2 Hz (57 % of the variance in the
    band, measured), but not at one sharp cadence, and at 9 m/s."""
    from gnssins.tuning.tune import _read

    path = ROOT / "examples" / "car-drive0708" / "tune.toml"
    rec = _read(load_config(path), path)
    c = cadence(rec.imu, kinematics(rec.gnss, rec.gnss_velocity))
    assert c is not None
    print(c.evidence())
    assert not c.on_foot and c.peak_share < 0.4


def test_the_rest_noise_is_white_under_a_tremor():
    """White noise of N per sqrt(s) at 166 Hz with a tremor (0.46 deg/s at 7.3 Hz, as in
    the simulated walk) over 35 s of rest in seven runs: the band's median periodogram
    finds N within its statistical error (about 4 % here), the Allan deviation at 1 s
    does not; a narrow-band sway inside the band (0.02 deg/s at 1.3 Hz, twice the
    noise's power over the band) moves the median by some per cent only."""

    def estimates(sway_deg_per_s: float) -> tuple[np.ndarray, np.ndarray]:
        rng = np.random.default_rng(3)
        values, allan = [], []
        for _ in range(7):
            t = np.arange(round(5.0 / dt)) * dt
            tremor = np.radians(0.46) * np.sin(2 * np.pi * 7.3 * t + rng.uniform(0, 6.3))
            sway = np.radians(sway_deg_per_s) * np.sin(2 * np.pi * 1.3 * t)
            white = n_true / np.sqrt(dt) * rng.standard_normal((t.size, 3))
            x = white + (tremor + sway)[:, None]
            values.append(_periodograms(x, dt))
            allan.append(_allan_1s(x, round(1.0 / dt)))
        return _band_white(np.concatenate(values)) / n_true, np.mean(allan, axis=0) / n_true

    dt, n_true = 1.0 / 166.0, np.radians(0.2) / 60.0
    band, allan = estimates(0.0)
    swayed, _ = estimates(0.02)
    print(band, allan, swayed)
    # Measured 0.97-1.00 of N (the Allan deviation at 1 s 3.9-4.2x); with the sway
    # 1.03-1.13.
    assert np.allclose(band, 1.0, atol=0.08)
    assert np.all(allan > 2.0)
    assert np.allclose(swayed, 1.0, atol=0.15)


@pytest.mark.parametrize(
    ("vehicle", "fields", "cls"),
    [
        ("pedestrian", {}, "on foot"),
        ("multicopter", {"duration_s": 360.0}, "airborne"),
        ("fixed-wing", {}, "airborne"),
    ],
)
def test_tune_finds_the_class_the_mounting_and_the_latency(tmp_path, vehicle, fields, cls):
    """The walk, the multicopter and the fixed wing as a logger writes them (the sensor's
    axes mounted 180/0/-90 deg, g and deg/s, a ms tick with an RTKLIB tag: `simulate
    --imu-format logger`), from `init --profile GRADE` (the class's) with its white noise
    3x too large, the layout, the tag, "estimate" for the mounting and the time offset:
    tune names the class with its evidence, finds the mounting and the latency, leaves the
    non-holonomic constraints off, and the tuned run uses the GNSS (and the rests) and
    passes."""
    sim = simulate(SimConfig.for_vehicle(vehicle, seed=4, **fields))
    write_simulation(sim, tmp_path, imu_format="logger", truth_rate_hz=10.0)
    meta = json.loads((tmp_path / "simulation.json").read_text())
    grade = VEHICLE_GRADE[vehicle]
    assert grade is not None
    write_template(
        tmp_path / "init.toml", grade, str(tmp_path / "imu.csv"), str(tmp_path / "gnss.pos")
    )
    text = (tmp_path / "init.toml").read_text()
    profile = IMU_PROFILES[grade]
    for key, value in {
        "imu_format": '"text"',
        "# imu_timetag": f'imu_timetag = "{tmp_path / "imu.csv.tag"}"',
        "rpy_deg": '"estimate"',
        "time_offset_s": '"estimate"',
        "antenna_m": str(list(sim.config.lever_arm_m)),
        "gyro_arw_deg_per_sqrt_h": str(3 * profile.gyro_arw_deg_per_sqrt_h),
        "accel_vrw_mps_per_sqrt_h": str(3 * profile.accel_vrw_mps_per_sqrt_h),
        **{k: json.dumps(v) for k, v in LAYOUT.items()},
    }.items():
        line = value if key.startswith("#") else f"{key} = {value}"
        text, n = re.subn(rf"(?m)^{key} = .*$", line, text, count=1)
        assert n == 1, key
    (tmp_path / "init.toml").write_text(text)
    result = tune(tmp_path / "init.toml", workers=1)
    write_tuned(result, tmp_path / "init.toml", tmp_path / "tuned.toml")
    notes = [n for n in result.notes if n.startswith("motion class")]
    print(notes, f"tuned in {result.seconds:.0f} s")
    aligned = {c.key: c for c in result.changes if c.section == "alignment"}
    for c in aligned.values():
        print(c)
    # The in-motion alignment's settings from the recording: the walk's 5 m/s become the
    # speed its own best window had, and the heading's sigma is the heading minus course
    # the tuned solution shows (the hand's 2.5 deg swing: RMS 1.9 deg, measured) with a
    # heading anywhere within the 3 deg turn (1.7 deg); 2.56 deg, 1.73 for the others.
    assert ("motion_min_speed_mps" in aligned) == (vehicle == "pedestrian")
    if vehicle == "pedestrian":
        assert aligned["motion_min_speed_mps"].new < 1.4
        assert "own best window" in aligned["motion_min_speed_mps"].evidence
    sd = aligned["motion_heading_sd_deg"].new
    assert (2.2 <= sd <= 3.2) if vehicle == "pedestrian" else (1.7 <= sd <= 2.0)
    assert notes and notes[0].startswith(f"motion class: {cls}")
    got = load_config(tmp_path / "tuned.toml")
    assert not got.filter.nhc
    m = got.imu_mounting
    d = mounting_matrix(m.rpy(), m.misalignment_deg) @ mounting_matrix((180.0, 0.0, -90.0)).T
    angle = np.degrees(np.arccos(np.clip((np.trace(d) - 1.0) / 2.0, -1.0, 1.0)))
    print(m, f"{angle:.2f} deg off", meta["logger_time_offset_s"])
    assert angle <= 1.0
    assert m.offset() == pytest.approx(meta["logger_time_offset_s"], abs=0.005)
    out = tmp_path / "out"
    r, _ = process_file(tmp_path / "tuned.toml", out_dir=out, reference=tmp_path / "truth.csv")
    assert not own_window_notes(got, r)
    s = json.loads((out / "summary.json").read_text())
    g, rv = s["measurements"], s["reverse_measurements"]
    print(g["gnss_position"], rv["gnss_position"], g["zupt"], r.verdict)
    for m in (g, rv):
        assert m["gnss_position"]["rejected"] <= 0.05 * m["gnss_position"]["used"]
    assert g["zupt"]["used"] > 0 or vehicle != "pedestrian"
    assert s["quality"]["verdict"] == "pass"
    tuned = against_truth(out, tmp_path / "truth.csv")
    process_file(tmp_path / "process.toml", out_dir=tmp_path / "true")
    true = against_truth(tmp_path / "true", tmp_path / "truth.csv")
    print("tuned", tuned, "true model", true)
    # Measured (2026-12-21): the walk 2.8 mm horizontal, heading 30.1 mgon, rms(error /
    # sigma) 0.86 / 0.95 / 0.86 (its true model 3.0 mm, 39.2 mgon; 53 mgon before the
    # rests' white noise came from the band's periodogram, which the tremor does not
    # raise, 37.6 before the ms stamps were regularized); the multicopter over 360 s
    # 4.7 mm, 53.8 mgon, 0.95 / 0.94 / 1.22 (true model 4.7 mm, 53.1 mgon, 0.92 / 0.93 /
    # 1.19); the fixed wing 5.8 mm, 14.0 mgon, 1.04 / 0.96 / 1.19 (true model 5.9 mm,
    # 14.3 mgon, 1.00 / 1.00 / 1.24).
    for k in ("horizontal_m", "heading_mgon"):
        assert tuned[k] <= 1.15 * true[k], k
    for k in ("position", "velocity", "attitude"):
        assert 0.8 <= tuned[k] <= 1.3, k


def test_a_vehicle_and_a_config_file_together_are_refused(tmp_path):
    (tmp_path / "sim.json").write_text('{"vehicle": "car"}')
    out = tmp_path / "out"
    args = ["simulate", "--out", str(out), "--vehicle", "pedestrian", "--config"]
    r = subprocess.run(
        [sys.executable, "-m", "gnssins", *args, str(tmp_path / "sim.json")],
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0 and r.stderr.count("\n") == 1 and "--vehicle" in r.stderr
    assert not out.exists()
