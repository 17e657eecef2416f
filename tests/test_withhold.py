"""Withheld GNSS epochs: the windows, the split, and the score — which, for the exact
truth against noise-free antenna positions, is zero to the interpolation error (the lever
arm is turned with the attitude); through `gnssins process` the windows really are
withheld and the summary scores forward and final solutions."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

from gnssins.io.trajectory import Trajectory
from gnssins.run.withhold import repeating_windows, score, split, summary
from gnssins.sim import SimConfig, SimResult, simulate, write_simulation


def test_repeating_windows():
    w = repeating_windows(100.0, 300.0, 60.0, 15.0, 45.0)
    assert w == [(145.0, 160.0), (205.0, 220.0), (265.0, 280.0)]
    assert repeating_windows(0.0, 50.0, 60.0, 15.0, 45.0) == [(45.0, 50.0)]


def exact_flight(**kw: Any) -> SimResult:
    """A flight whose GNSS positions are the exact antenna positions (1 um noise) and
    whose IMU has no errors."""
    return simulate(
        SimConfig(
            **kw, gnss_sigma_horizontal_m=1e-6, gnss_sigma_vertical_m=1e-6, sensor_errors=False
        )
    )


def test_truth_scores_zero_against_exact_antenna_positions():
    sim = exact_flight(duration_s=900.0, rest_s=100.0, imu_rate_hz=100.0, seed=2)
    t0 = float(sim.gnss.time_s[0])
    windows = repeating_windows(t0, float(sim.gnss.time_s[-1]), 60.0, 15.0, 45.0)
    kept, withheld = split(sim.gnss, windows)
    assert len(kept) + len(withheld) == len(sim.gnss)
    assert len(withheld.time_s) == pytest.approx(len(sim.gnss.time_s) * 15 / 60, rel=0.03)
    s = score(Trajectory(state=sim.truth.state), withheld, windows, sim.config.lever_arm_m)
    assert len(s) == len(windows)
    worst = max(w.max_m for w in s)
    print(f"truth vs exact antenna positions: max {worst:.2e} m")
    assert worst < 1e-3
    # Without the lever arm the 1.2 m antenna height above the IMU would show in turns.
    no_lever = score(Trajectory(state=sim.truth.state), withheld, windows, (0.0, 0.0, 0.0))
    assert max(w.max_m for w in no_lever) > 0.05
    out = summary({"final": s})
    assert out["final"]["max_m"] == worst and len(out["final"]["windows"]) == len(windows)


def test_process_withholds_and_scores(tmp_path):
    d = tmp_path / "data"
    sim = simulate(SimConfig(duration_s=900.0, rest_s=100.0, imu_rate_hz=100.0, seed=3))
    write_simulation(sim, d, imu_format="npz", truth_rate_hz=1.0)
    cfg = d / "process.toml"
    text = cfg.read_text()
    assert "withhold_gnss_every_s = 0.0" in text
    cfg.write_text(text.replace("withhold_gnss_every_s = 0.0", "withhold_gnss_every_s = 60.0"))
    r = subprocess.run(
        [sys.executable, "-m", "gnssins", "process", str(cfg), "--out", str(tmp_path / "o"), "-q"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    w = s["withheld_gnss"]
    n_all = len(sim.gnss.time_s)
    used = (
        s["measurements"]["gnss_position"]["used"] + s["measurements"]["gnss_position"]["rejected"]
    )
    assert used == pytest.approx(n_all * 45 / 60, rel=0.03)
    print(
        "forward",
        w["forward"]["rms_m"],
        w["forward"]["max_m"],
        "final",
        w["final"]["rms_m"],
        w["final"]["max_m"],
    )
    # Navigation grade: 15 s without GNSS costs centimetres forward, less smoothed.
    assert w["final"]["max_m"] < w["forward"]["max_m"] < 0.2
    assert np.isfinite(w["final"]["rms_m"])
    assert "Withheld GNSS epochs" in (tmp_path / "o" / "report.html").read_text()


def test_imu_outside_the_gnss_span_is_cut():
    from gnssins.run.process import within_gnss

    sim = simulate(SimConfig(duration_s=900.0, rest_s=100.0, imu_rate_hz=20.0, seed=1))
    g = sim.gnss.subset(sim.gnss.time_s > sim.gnss.time_s[0] + 20.0)
    notes: list[str] = []
    cut = within_gnss(sim.imu, g, notes)
    assert cut[0, 0] >= g.time_s[0] - 1.0 and cut[0, 0] - (g.time_s[0] - 1.0) < 0.05
    assert cut[-1, 0] == sim.imu[-1, 0]
    assert np.shares_memory(cut, sim.imu)  # a slice, not a copy of the record
    assert len(notes) == 1 and "before the first GNSS epoch" in notes[0]
    assert within_gnss(sim.imu, sim.gnss, []) is sim.imu


def test_split_is_the_union_of_overlapping_windows_and_refuses_withholding_all():
    from gnssins.errors import InputError
    from gnssins.io.gnss import GnssPositions

    n = 100
    g = GnssPositions(
        time_s=np.arange(n, dtype=float),
        lat_rad=np.full(n, 0.84),
        lon_rad=np.full(n, 0.28),
        height_m=np.full(n, 300.0),
        sd_neu_m=np.full((n, 3), 0.02),
    )
    # Overlapping and nested windows, unsorted: the epochs in any of them, by the old
    # per-window masks.
    windows = [(30.0, 50.0), (10.0, 20.0), (40.0, 60.0), (45.0, 47.0), (90.5, 90.7)]
    inside = np.zeros(n, bool)
    for a, b in windows:
        inside |= (g.time_s >= a) & (g.time_s < b)
    kept, withheld = split(g, windows)
    np.testing.assert_array_equal(withheld.time_s, g.time_s[inside])
    np.testing.assert_array_equal(kept.time_s, g.time_s[~inside])
    with pytest.raises(InputError, match=r"withhold 99 of the 100 GNSS epochs"):
        split(g, [(0.0, 99.0)])


def test_a_pos_file_with_a_time_no_gnss_receiver_had_is_refused(tmp_path):
    """A UTC .pos (or RTKLIB events) file stamped 9999-12-31: the leap seconds overflowed
    Python's calendar (an OverflowError, exit 2); now one line naming the line."""
    from gnssins.errors import FileFormatError
    from gnssins.io.events import read_events
    from gnssins.io.gnss import read_rtklib_pos

    head = (
        "% program   : RTKPOST ver.2.4.3\n"
        "%  UTC                   latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)"
        "   sde(m)   sdu(m)\n"
    )
    row = "   48.200000000   16.370000000   300.0000   1   8   0.0100   0.0100   0.0200\n"
    p = tmp_path / "x_events.pos"
    for stamp in ("9999/12/31 23:59:59.000", "2150/01/01 00:00:00.000"):
        p.write_text(head + "2026/12/20 10:00:00.000" + row + stamp + row)
        for read in (read_rtklib_pos, read_events):
            with pytest.raises(FileFormatError, match=r"x_events\.pos, line 4: "):
                read(p)


def test_withheld_epochs_in_a_gap_of_the_solution_are_not_scored():
    """A solution with a gap (a bridged IMU gap) is scored on the withheld epochs around
    it; those inside it have no solution to interpolate and are left out, no error."""
    sim = exact_flight(duration_s=400.0, rest_s=60.0, imu_rate_hz=20.0, seed=3)
    st = sim.truth.state
    t0 = float(sim.gnss.time_s[0])
    windows = [(t0 + 150.0, t0 + 170.0)]
    _, withheld = split(sim.gnss, windows)
    whole = score(Trajectory(state=st), withheld, windows, sim.config.lever_arm_m)
    cut = (st[:, 0] > t0 + 158.0) & (st[:, 0] < t0 + 162.0)
    gapped = score(Trajectory(state=st[~cut]), withheld, windows, sim.config.lever_arm_m)
    # From the last solution epoch before the gap (an epoch there counts as in it) to the
    # first after it.
    kept = st[~cut, 0]
    before, after = kept[kept <= t0 + 158.0][-1], kept[kept >= t0 + 162.0][0]
    inside = np.sum((withheld.time_s >= before) & (withheld.time_s < after))
    assert inside > 0 and gapped[0].epochs == whole[0].epochs - inside
    assert gapped[0].max_m < 1e-3
