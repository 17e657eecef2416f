"""`gnssins tune` on simulated flights with exact truth: a tactical-grade IMU mounted
turned by 90 deg, its clock 0.123 s off, the config from `gnssins init --profile
tactical` with the white noise 3x wrong. The tuner must find the mounting and the clock
and give a solution as accurate as, and with sigmas as honest as, the run with the true
model; the objective, the written config and the refusals are checked too."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib

import numpy as np
import pytest
import tomli_w

from gnssins.commands.cli import TUNE_OBJECTIVES, main
from gnssins.commands.init import write_template
from gnssins.config import load_config
from gnssins.io.imu import mounting_matrix, read_npz_imu, write_npz_imu
from gnssins.run.measurements import kind_code
from gnssins.sim import SimConfig, profile_errors, simulate, write_simulation
from gnssins.tuning.tune import (
    HUBER_C,
    LEVER_ARM_OBSERVABLE_SD_M,
    OBJECTIVES,
    _regress,
    _vertex,
    loglik,
    tune,
    write_tuned,
)

from .truth import against_truth

#: The sensor's mounting in the vehicle and its clock error, to be found.
MOUNT_RPY = (0.0, 0.0, 90.0)
CLOCK_S = 0.123


def gnssins(*args):
    return subprocess.run([sys.executable, "-m", "gnssins", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A 900 s tactical flight at 100 Hz; the IMU file in sensor axes and clock, and a
    config from `init --profile tactical` with the white noise 3x too large."""
    d = tmp_path_factory.mktemp("tune")
    sim = simulate(
        SimConfig(
            duration_s=900.0, rest_s=90.0, imu_rate_hz=100.0, seed=21, **profile_errors("tactical")
        )
    )
    write_simulation(sim, d, imu_format="npz", truth_rate_hz=10.0)
    imu = read_npz_imu(d / "imu.npz")
    c_bs = mounting_matrix(MOUNT_RPY)
    sensor = imu.copy()
    sensor[:, 1:4] = imu[:, 1:4] @ c_bs
    sensor[:, 4:7] = imu[:, 4:7] @ c_bs
    # The sensor's clock runs CLOCK_S behind: time_offset_s = +CLOCK_S corrects it.
    sensor[:, 0] -= CLOCK_S
    write_npz_imu(d / "sensor.npz", sensor)
    write_template(d / "init.toml", "tactical", str(d / "sensor.npz"), str(d / "gnss.pos"))
    text = (d / "init.toml").read_text()
    text = re.sub(r"(?m)^rpy_deg = .*$", 'rpy_deg = "estimate"', text)
    text = re.sub(r"(?m)^time_offset_s = .*$", 'time_offset_s = "estimate"', text)
    text = re.sub(r"(?m)^antenna_m = .*$", f"antenna_m = {list(sim.config.lever_arm_m)}", text)
    text = re.sub(r"(?m)^gyro_arw_deg_per_sqrt_h = .*$", "gyro_arw_deg_per_sqrt_h = 0.15", text)
    text = re.sub(r"(?m)^accel_vrw_mps_per_sqrt_h = .*$", "accel_vrw_mps_per_sqrt_h = 0.15", text)
    # A scanner and a camera with its events: tune fits the navigation, the sensors stay.
    (d / "events.txt").write_text("".join(f"{345_900.0 + 10 * k:.1f} img{k}\n" for k in range(5)))
    text = text.replace("[input]\n", '[input]\nevents = "events.txt"\n', 1)
    text += '\n[[sensor]]\nname = "lidar"\nkind = "scanner"\n\n[[sensor]]\nname = "cam"\n'
    (d / "wrong.toml").write_text(text)
    return d


@pytest.fixture(scope="module")
def tuned(flight):
    result = tune(flight / "wrong.toml", workers=1)
    write_tuned(result, flight / "wrong.toml", flight / "tuned.toml")
    return result


def accuracy(d, config, tmp):
    """Horizontal RMS (m), heading RMS (mgon) and rms(error / sigma) of position,
    velocity and attitude against the truth after the first 200 s."""
    r = gnssins("process", str(config), "--out", str(tmp), "--quiet")
    assert r.returncode == 0, r.stderr
    return against_truth(tmp, d / "truth.csv", skip_s=200.0)


@pytest.mark.long(34)
def test_mounting_and_clock_are_found(tuned):
    cfg = tuned.config.imu_mounting
    print(cfg, [c.evidence for c in tuned.changes if c.key in ("rpy_deg", "time_offset_s")])
    assert cfg.rpy() == MOUNT_RPY
    # Measured +0.1226 s.
    assert cfg.offset() == pytest.approx(CLOCK_S, abs=0.005)
    assert cfg.misalignment_deg == (0.0, 0.0, 0.0)  # an aircraft: nothing to tell it by


def test_tuned_solution_is_accurate_and_honest(flight, tuned, tmp_path):
    true_model = flight / "process.toml"
    ref = accuracy(flight, true_model, tmp_path / "true")
    got = accuracy(flight, flight / "tuned.toml", tmp_path / "tuned")
    print("true model", ref)
    print("tuned", got)
    # The position is as good as with the true model.
    assert got["horizontal_m"] <= 1.1 * ref["horizontal_m"] + 0.001
    for group in ("position", "velocity", "attitude"):
        assert 0.7 <= got[group] <= 1.3, group


def test_tuned_config_records_its_evidence(flight, tuned):
    text = (flight / "tuned.toml").read_text()
    cfg = load_config(flight / "tuned.toml")
    assert cfg.estimates() == []
    lines = text.splitlines()
    for c in tuned.changes:
        i = next(k for k, s in enumerate(lines) if s.startswith(f"{c.key} = "))
        assert lines[i - 1].startswith("# was "), c.key
    # Input paths still point at the files (written relative to the tuned config).
    data = tomllib.loads(text)
    assert (flight / data["input"]["imu"]).resolve() == (flight / "sensor.npz").resolve()
    assert (flight / data["input"]["events"]).resolve() == (flight / "events.txt").resolve()
    # A config with sensors is tuned (it was refused: "set [output] sbet = true"), and
    # keeps them.
    assert [(x.name, x.kind) for x in cfg.sensor] == [("lidar", "scanner"), ("cam", "camera")]
    # The rests set the detector and the white noise per axis.
    keys = {(c.section, c.key) for c in tuned.changes}
    assert ("static_detection", "accel_sd_mps2") in keys
    assert isinstance(cfg.imu.gyro_arw_deg_per_sqrt_h, tuple)


def test_the_cli_writes_the_config_and_the_report(flight, tuned, tmp_path, monkeypatch, capsys):
    """The command around the tuning of the fixture (in this process, given the fixture's
    result: ``tune`` itself runs from the command line in test_quality, test_tune_real
    and the README)."""
    seen = []

    def fitted(config, workers, tell, scheduler, objective):
        seen.append((config, workers, scheduler, objective))
        return tuned

    monkeypatch.setattr("gnssins.tuning.tune.tune", fitted)
    args = ["tune", str(flight / "wrong.toml"), "--out", str(flight / "cli.toml")]
    code = main([*args, "--report", str(tmp_path / "rep"), "--workers", "2"])
    out = capsys.readouterr()
    assert code == 0, out.err
    assert seen == [(str(flight / "wrong.toml"), 2, None, "bridging")]
    assert set(TUNE_OBJECTIVES) == set(OBJECTIVES)
    assert "objectives over" in out.out
    assert "rpy_deg" in out.out and "wrote" in out.out
    assert (flight / "cli.toml").read_text() == (flight / "tuned.toml").read_text()
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "What the tuner set" in page and "Likelihood profiles" in page
    assert "the likelihood&#x27;s noise" in page or "the likelihood's noise" in page
    assert (tmp_path / "rep" / "plots" / "likelihood_profiles.png").is_file()


def test_process_refuses_an_estimate_left(flight, tmp_path):
    r = gnssins("process", str(flight / "wrong.toml"), "--out", str(tmp_path / "o"))
    assert r.returncode == 1
    assert '[imu_mounting] rpy_deg = "estimate"' in r.stderr and "gnssins tune" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_process_estimates_the_lever_arm_with_its_block(flight, tmp_path):
    """The true model with the antenna lever arm off by 30 / -20 / 25 cm and the
    lever-arm block: summary.json holds the true lever arm within 3 sigma, a sigma below
    5 cm (measured on this 15 min flight: errors 7.1 / 2.0 / 2.8 cm, sd 2.9 / 2.3 /
    1.9 cm)."""
    data = tomllib.loads((flight / "process.toml").read_text())
    true = np.array(data["lever_arm"]["antenna_m"])
    wrong = true + np.array([0.3, -0.2, 0.25])
    data["lever_arm"]["antenna_m"] = wrong.tolist()
    data["filter"]["states"] = ["accel_bias", "gyro_drift", "lever_arm"]
    (flight / "lever.toml").write_text(tomli_w.dumps(data))
    r = gnssins("process", str(flight / "lever.toml"), "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    est, sd = np.array(s["lever_arm"]["estimated_m"]), np.array(s["lever_arm"]["sd_m"])
    print("lever arm", est, "sd", sd, "true", true)
    assert s["lever_arm"]["configured_m"] == pytest.approx(wrong.tolist())
    assert np.all(np.abs(est - true) < np.maximum(3 * sd, 0.002))
    assert np.all(sd < 0.05)
    assert "antenna lever arm" in (tmp_path / "o" / "report.html").read_text()


@pytest.mark.long(38)
def test_tune_estimates_the_lever_arm(flight, tmp_path):
    """`antenna_m = "estimate"`: the tuned config holds the lever arm within 3 sigma of
    the truth (the sigma of the evidence) and 10 cm, with the evidence, and no lever-arm
    block left."""
    true = np.array(tomllib.loads((flight / "process.toml").read_text())["lever_arm"]["antenna_m"])
    text = (flight / "wrong.toml").read_text()
    text = re.sub(r"(?m)^antenna_m = .*$", 'antenna_m = "estimate"', text)
    (flight / "tune-lever.toml").write_text(text)
    result = tune(flight / "tune-lever.toml", workers=1, objective="likelihood")
    got = np.array(result.config.lever_arm.antenna())
    change = next(c for c in result.changes if c.key == "antenna_m")
    sd = np.array(
        [float(x) for x in re.findall(r"sd x/y/z ([-\d./]+) m", change.evidence)[0].split("/")]
    )
    print("tuned lever arm", got, "sd", sd, "true", true, result.notes)
    assert np.all(np.abs(got - true) < np.maximum(3 * sd, 0.002))
    # Within 10 cm where the tuner calls the axis observable; along the track at 50 m/s
    # the lever arm and the time offset are one unknown (measured: x 0.199 m, sd 6.6 cm of
    # which the filter's 2.9 cm, the offset's 1.5 ms times the speed the rest), and it says
    # so.
    observable = sd <= LEVER_ARM_OBSERVABLE_SD_M
    assert np.all(np.abs(got - true)[observable] < 0.1)
    assert observable[1] and observable[2]
    weak = " ".join(n for n in result.notes if n.startswith("lever arm"))
    named = [a for a, ok in zip("xyz", observable, strict=True) if not ok]
    assert all(f"lever arm {a}" in weak for a in named)
    assert "lever_arm" not in result.config.filter.states
    assert result.config.lever_arm.antenna_sd_m == 0.5
    assert change.old == "estimate" and "lever-arm state block" in change.evidence
    assert result.config.imu_mounting.rpy() == MOUNT_RPY


def test_a_record_without_rest_tunes_the_rest(tmp_path):
    """The flight from after the take-off: no rest, so no rest-based values (said so),
    the rest is still tuned and the config runs."""
    sim = simulate(
        SimConfig(
            duration_s=900.0,
            rest_s=60.0,
            imu_rate_hz=100.0,
            seed=22,
            **profile_errors("tactical"),
            window_start_s=150.0,
            window_end_s=800.0,
        )
    )
    write_simulation(sim, tmp_path, imu_format="npz", truth_rate_hz=None)
    result = tune(tmp_path / "process.toml", workers=1, objective="likelihood")
    print(result.notes)
    assert any("rest-based parts not tuned" in n for n in result.notes)
    assert not any(c.section == "static_detection" for c in result.changes)
    write_tuned(result, tmp_path / "process.toml", tmp_path / "tuned.toml")
    r = gnssins("process", str(tmp_path / "tuned.toml"), "--out", str(tmp_path / "o"), "-q")
    assert r.returncode in (0, 3), r.stderr


def test_loglik_is_the_prediction_error_decomposition():
    """-1/2 sum(ln det S + d^2) of the data kinds, d^2 linear beyond HUBER_C, from the
    rows' exact terms (columns 13-14: a jointly gated record's own normalized innovation
    and ln det S; a satellite's given the epoch's others), not their marginal ones."""
    rows = np.zeros((4, 15))
    kinds = ["gnss_position", "gnss_position", "zupt", "gnss_velocity"]  # ZUPT: not data
    rows[:, 1] = [kind_code(k) for k in kinds]
    rows[:, 13] = [1.0, 2.0 * HUBER_C, 0.5, 2.0]
    rows[:, 14] = [np.log(4.0), np.log(9.0), 1.0, 0.0]
    # The marginal columns do not count.
    rows[:, 8] = 99.0
    rows[:, 11] = -99.0
    huber = 2.0 * HUBER_C * (2.0 * HUBER_C) - HUBER_C**2
    expected = -0.5 * ((np.log(4.0) + 1.0) + (np.log(9.0) + huber) + (0.0 + 4.0))
    assert loglik(rows) == pytest.approx(expected, rel=1e-12)


def test_parabola_vertex():
    u = np.array([0.0, 1.0, 3.0])
    assert _vertex(u, -((u - 1.7) ** 2) + 5.0) == pytest.approx(1.7, abs=1e-12)
    assert np.isnan(_vertex(u, (u - 1.7) ** 2))  # a minimum: no vertex to go to


def test_regression_t_counts_serial_correlation():
    """The slip / squat regression's t value (`tune._regress`) on series as smooth as a
    vehicle's: AR(1) residuals (lag-one 0.9) and regressor (0.95). Under no effect t is
    standard normal; ignoring the correlation it would be about 3.6 times wider."""
    rng = np.random.default_rng(1)

    def ar1(n: int, rho: float) -> np.ndarray:
        e = rng.standard_normal(n) * np.sqrt(1.0 - rho**2)
        e[0] /= np.sqrt(1.0 - rho**2)
        out = np.empty(n)
        acc = 0.0
        for i in range(n):
            acc = rho * acc + e[i]
            out[i] = acc
        return out

    n = 2000
    null, effect = [], []
    for _ in range(200):
        x = np.column_stack([10.0 + ar1(n, 0.99), ar1(n, 0.95)])
        noise = ar1(n, 0.9)
        null.append(_regress(0.3 * x[:, 0] + noise, x)[1])
        effect.append(_regress(0.3 * x[:, 0] + 0.5 * x[:, 1] + noise, x)[1])
    null_t, effect_t = np.array(null), np.array(effect)
    print("t under no effect: sd", null_t.std(), "share |t| >= 3", np.mean(np.abs(null_t) >= 3))
    assert 0.8 <= null_t.std() <= 1.2
    assert np.mean(np.abs(null_t) >= 3.0) <= 0.02
    # An effect of half the noise's sd on a unit regressor is shown every time.
    assert np.all(effect_t >= 3.0)


def test_a_code_solution_whose_sigmas_are_too_large_is_scaled_down(tmp_path):
    """Single-point-like GNSS (1 m noise, 1 Hz) whose file states five times its sigmas,
    as RTKLIB's single-point solutions do: the scale goes down to the truth's 0.2 (it
    was held at >= 1 for every solution with its own sigmas: 0.2012 measured on
    2026-12-20, 19 s with 2 workers). A carrier-phase solution's floor stays 1."""
    import dataclasses

    from gnssins.io.gnss import read_rtklib_pos, write_rtklib_pos
    from gnssins.tuning.tune import MIN_GNSS_SD_SCALE, gnss_sd_scale_low

    d = tmp_path
    sim = simulate(
        SimConfig(
            duration_s=900.0,
            rest_s=90.0,
            imu_rate_hz=100.0,
            seed=21,
            gnss_rate_hz=1.0,
            gnss_sigma_horizontal_m=1.0,
            gnss_sigma_vertical_m=2.0,
            **profile_errors("tactical"),
        )
    )
    write_simulation(sim, d, imu_format="npz", truth_rate_hz=1.0)
    g = read_rtklib_pos(d / "gnss.pos")
    stated = dataclasses.replace(g, sd_neu_m=5.0 * g.sd_neu_m)
    assert gnss_sd_scale_low(stated) == 0.1
    write_rtklib_pos(d / "gnss.pos", stated, g.week)
    rtk = dataclasses.replace(g, sd_neu_m=np.full_like(g.sd_neu_m, 0.02))
    assert gnss_sd_scale_low(rtk) == MIN_GNSS_SD_SCALE
    write_template(d / "init.toml", "tactical", str(d / "imu.npz"), str(d / "gnss.pos"))
    text = (d / "init.toml").read_text()
    text = re.sub(r"(?m)^antenna_m = .*$", f"antenna_m = {list(sim.config.lever_arm_m)}", text)
    (d / "code.toml").write_text(text)
    result = tune(d / "code.toml", workers=1, objective="likelihood")
    scale = result.config.input.gnss_sd_scale
    print(f"tuned GNSS sigma scale {scale} (truth 0.2)")
    assert 0.15 < scale < 0.27
