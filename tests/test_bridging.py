"""The bridging objective of `gnssins tune` (gnssins.tuning.bridging) on a simulated
tactical flight with exact truth: the folds' windows, the score against the withheld
epochs, the true model left as it is with honest sigmas in the windows, and a gyro noise
16x too small raised by the search."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from gnssins.config import load_config
from gnssins.run.inputs import read_recording
from gnssins.run.process import run, within_gnss
from gnssins.run.withhold import deviations, inside, outside, split
from gnssins.sim import SimConfig, profile_errors, simulate, write_simulation
from gnssins.tuning import bridging
from gnssins.tuning.tune import (
    Evaluator,
    Tuning,
    _arrays,
    _bridging,
    evaluate_bridge,
    forward_only,
)


def test_folds_interleave_windows_of_every_length():
    t0, t1 = 1000.0, 1000.0 + 900.0
    folds = bridging.folds(t0, t1)
    assert len(folds) == bridging.FOLDS
    starts = sorted(a - t0 for f in folds for a, _ in f)
    # Every PERIOD_S / FOLDS from START_S on, each pass one window per period.
    step = bridging.PERIOD_S / bridging.FOLDS
    assert starts[0] == bridging.START_S
    assert np.allclose(np.diff(starts), step)
    for k, f in enumerate(folds):
        lengths = [b - a for a, b in f]
        # The lengths in turn, the k-th first; every window inside the record.
        assert lengths[:3] == [bridging.LENGTHS_S[(k + j) % 3] for j in range(3)]
        assert all(b < t1 for _, b in f)
        assert np.allclose(np.diff([a for a, _ in f]), bridging.PERIOD_S)


def test_velocity_and_heading_rows_are_withheld_with_the_positions():
    rows = np.column_stack([np.arange(10.0), np.ones(10)])
    windows = [(2.0, 4.0), (3.0, 6.0)]
    assert inside(rows[:, 0], windows).tolist() == [t in (2, 3, 4, 5) for t in range(10)]
    assert outside(rows, windows)[:, 0].tolist() == [0, 1, 6, 7, 8, 9]
    assert outside(None, windows) is None and outside(rows, []) is rows


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A 900 s tactical flight at 100 Hz with its true-model config."""
    d = tmp_path_factory.mktemp("bridging")
    sim = simulate(
        SimConfig(
            duration_s=900.0, rest_s=60.0, imu_rate_hz=100.0, seed=31, **profile_errors("tactical")
        )
    )
    write_simulation(sim, d, imu_format="npz", truth_rate_hz=10.0)
    return d


def bridged(d, name: str, text: str):
    """The bridging search from the config ``text``: its result and the tuning."""
    (d / name).write_text(text)
    cfg = load_config(d / name)
    rec = read_recording(cfg, d / name)
    t = Tuning(cfg)
    t.start_imu = cfg.imu
    ev = Evaluator(_arrays(rec), 1)
    (cur,) = ev.map([t.cfg])
    return _bridging(t, ev, rec, cur.loglik), t


@pytest.mark.long(10)
def test_the_score_is_the_deviation_from_the_withheld_epochs(flight):
    """One pass of the score against its withheld epochs, and the same forward solution
    against the true antenna positions (gnss_truth.csv): the two deviations differ by the
    simulated GNSS noise of each epoch, so their RMS by at most its RMS."""
    cfg = forward_only(load_config(flight / "process.toml"))
    rec = read_recording(cfg, flight / "process.toml")
    g = rec.gnss
    windows = bridging.folds(float(g.time_s[0]), float(g.time_s[-1]))[0]
    b = evaluate_bridge(cfg.model_dump(), windows, _arrays(rec))
    assert b.error is None and b.windows == len(windows)
    assert b.epochs == int(np.count_nonzero(inside(g.time_s, windows)))
    # The same pass, then its deviation from the truth at the withheld epochs.
    kept, withheld = split(g, windows)
    res = run(cfg, within_gnss(rec.imu, g, []), kept)
    truth = np.loadtxt(flight / "gnss_truth.csv", delimiter=",", skiprows=1)
    k = np.searchsorted(truth[:, 0], withheld.time_s)
    assert np.allclose(truth[k, 0], withheld.time_s)
    exact = dataclasses.replace(
        withheld, lat_rad=np.radians(truth[k, 1]), lon_rad=np.radians(truth[k, 2])
    )
    lever = cfg.lever_arm.antenna()
    d = [np.hypot(w.north_m, w.east_m) for w in deviations(res.forward, exact, windows, lever)]
    rms_truth = float(np.sqrt(np.mean(np.concatenate(d) ** 2)))
    noise = float(np.sqrt(np.mean(np.sum(truth[k, 4:6] ** 2, axis=1))))
    print(b.summary(), rms_truth, noise)
    assert abs(b.rms_m - rms_truth) <= noise
    # The solution misses the withheld epochs by decimetres (tactical, 10-30 s).
    assert 0.05 < b.rms_m < 0.5 and b.max_m < 2.0
    assert b.geometric_mean_m <= b.rms_m


@pytest.mark.long(12)
def test_the_true_model_stays_and_bridges_with_honest_sigmas(flight):
    result, t = bridged(flight, "true.toml", (flight / "process.toml").read_text())
    assert result is not None
    lik, tuned = result["likelihood"], result["bridging"]
    print(lik, tuned)
    # Measured (2026-12-21): nothing moved, 55 windows, geometric mean 0.095 m, RMS
    # 0.455 m, rms(deviation / sigma) 1.04.
    assert not t.changes
    assert tuned == {k: v for k, v in lik.items() if k != "loglik"}
    assert tuned["windows"] >= 50
    assert tuned["geometric_mean_rms_m"] < 0.12
    assert 0.8 <= tuned["rms_over_sigma"] <= 1.3


@pytest.mark.long(16)
def test_a_gyro_noise_too_small_is_raised_for_bridging(flight):
    text = (flight / "process.toml").read_text()
    true_arw = float(re.search(r"(?m)^gyro_arw_deg_per_sqrt_h = (.*)$", text).group(1))
    wrong = re.sub(
        r"(?m)^gyro_arw_deg_per_sqrt_h = .*$",
        f"gyro_arw_deg_per_sqrt_h = {true_arw / 16}",
        text,
    )
    result, t = bridged(flight, "wrong.toml", wrong)
    assert result is not None
    lik, tuned = result["likelihood"], result["bridging"]
    print(lik, tuned, [(c.key, c.new) for c in t.changes.values()])
    # Measured: ARW 1/16 -> 1/4 of the truth (two steps), geometric mean 0.118 -> 0.092 m
    # (true model 0.095), rms(deviation / sigma) 1.83 -> 1.08.
    assert t.cfg.imu.gyro_arw_deg_per_sqrt_h > true_arw / 16
    assert tuned["geometric_mean_rms_m"] < 0.95 * lik["geometric_mean_rms_m"]
    assert tuned["rms_over_sigma"] < lik["rms_over_sigma"]
    evidence = t.changes[("imu", "gyro_arw_deg_per_sqrt_h")].evidence
    assert re.search(r"bridging across \d+ withheld windows: geometric mean RMS", evidence)
