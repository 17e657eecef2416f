"""Non-holonomic constraints: the simulated helicopter never slips sideways (its vertical
body velocity is not zero: it climbs level), so with the lateral constraint alone a MEMS
solution through a 45 s GNSS outage drifts less; the updates run only while moving and
outside rest periods. A simulated car whose body slips in turns and squats when it speeds
up breaks the plain constraint: with the slip and pitch per acceleration in the model the
forward solution through outages is accurate and honest again, and `gnssins tune` finds
both coefficients."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from gnssins.commands.init import write_template
from gnssins.config import (
    IMU_PROFILES,
    FilterSection,
    LeverArmSection,
    OutputSection,
    ProcessConfig,
)
from gnssins.run.measurements import kind_code
from gnssins.run.process import run
from gnssins.sim import SimConfig, profile_errors, simulate, write_simulation
from gnssins.tuning.tune import tune

from .test_motion import deviation

OUTAGE = (700.0, 745.0)


def test_lateral_constraint_bounds_the_drift_in_an_outage():
    sim = simulate(
        SimConfig(
            duration_s=1800.0,
            rest_s=120.0,
            imu_rate_hz=100.0,
            seed=4,
            outages_s=[OUTAGE],
            **profile_errors("mems"),
        )
    )
    worst = {}
    for nhc in (False, True):
        cfg = ProcessConfig(
            imu=IMU_PROFILES["mems"],
            lever_arm=LeverArmSection(antenna_m=sim.config.lever_arm_m),
            filter=FilterSection(
                nhc=nhc, nhc_lateral_sd_mps=0.05, nhc_vertical_sd_mps=100.0, smooth="off"
            ),
            output=OutputSection(decimation=10),
        )
        r = run(cfg, sim.imu, sim.gnss)
        d = deviation(r.forward, sim)
        t = r.forward.time - sim.config.start_tow_s
        m = (t >= OUTAGE[0]) & (t <= OUTAGE[1])
        worst[nhc] = float(np.hypot(d[m, 0], d[m, 1]).max())
        upd = r.innovations[r.innovations[:, 1] == kind_code("nhc")]
        if nhc:
            # Every 0.2 s while moving (> 1 m/s) outside the rests: about 1800 - 2 x 120 s
            # less the slow take-off and landing; all accepted.
            assert 7000 <= len(upd) <= 7800 and np.all(upd[:, 9] > 0.5)
            still = np.zeros(len(upd), bool)
            for a, b in r.static_intervals:
                still |= (upd[:, 0] >= a) & (upd[:, 0] <= b)
            assert not still.any()
        else:
            assert len(upd) == 0
    print(f"max horizontal error in the outage: {worst[False]:.3f} m, with NHC {worst[True]:.3f} m")
    assert worst[True] <= 0.8 * worst[False]


#: The simulated car's slip and suspension pitch (deg per m/s^2; the real car of
#: shared/data/real: -0.15 and +0.35).
SLIP, SQUAT = -0.25, 0.35
CAR = SimConfig.for_vehicle(
    "car", car_slip_deg_per_mps2=SLIP, car_pitch_deg_per_mps2=SQUAT, seed=3
)  # 15 m/s, turns at 2.1 m/s^2, MEMS at 100 Hz, GNSS at 1 Hz (sim.VEHICLE_DEFAULTS)


def test_slip_and_squat_in_the_model_keep_a_car_on_track_through_outages():
    # 30 s outages over the slow-down in the middle of every line (15 -> 7.5 -> 15 m/s).
    t0 = CAR.start_tow_s
    lines = simulate(CAR).lines
    outages = [(0.5 * (a + b) - t0 - 15.0, 0.5 * (a + b) - t0 + 15.0) for a, b in lines]
    sim = simulate(dataclasses.replace(CAR, outages_s=outages))
    got = {}
    for dynamics in (False, True):
        f = FilterSection(
            nhc=True,
            nhc_lateral_sd_mps=0.05,
            nhc_vertical_sd_mps=0.05,
            nhc_slip_deg_per_mps2=SLIP if dynamics else 0.0,
            nhc_pitch_deg_per_mps2=SQUAT if dynamics else 0.0,
            smooth="off",
        )
        cfg = ProcessConfig(
            imu=IMU_PROFILES["mems"],
            lever_arm=LeverArmSection(antenna_m=sim.config.lever_arm_m),
            filter=f,
            output=OutputSection(decimation=10),
        )
        fwd = run(cfg, sim.imu, sim.gnss).forward
        d = deviation(fwd, sim)
        t = fwd.time - t0
        m = np.zeros(len(t), bool)
        for a, b in outages:
            m |= (t >= a) & (t <= b)
        z = d[m, 0:2] / fwd.sd[m, 0:2]
        got[dynamics] = (
            float(np.hypot(d[m, 0], d[m, 1]).max()),
            float(np.sqrt(np.mean(z**2))),
        )
    print("outage max (m), rms(error / sigma) horizontal: plain", got[False], "dynamic", got[True])
    # Measured: plain 4.39 m, 1.8 (the squat read as a pitch error leaks gravity along the
    # track, and the sigma does not know it); with the coefficients 1.96 m, 1.01.
    assert got[True][0] <= 0.6 * got[False][0]
    assert 0.7 <= got[True][1] <= 1.3
    assert got[False][1] > 1.4


@pytest.mark.long(43)
@pytest.mark.parametrize("slip", [SLIP, 0.0])
def test_tune_finds_the_slip_and_the_squat(tmp_path, slip):
    sim = simulate(dataclasses.replace(CAR, car_slip_deg_per_mps2=slip))
    write_simulation(sim, tmp_path, imu_format="npz", truth_rate_hz=1.0)
    write_template(
        tmp_path / "init.toml", "mems", str(tmp_path / "imu.npz"), str(tmp_path / "gnss.pos")
    )
    text = (tmp_path / "init.toml").read_text()
    text = re.sub(r"(?m)^antenna_m = .*$", f"antenna_m = {list(CAR.lever_arm_m)}", text)
    (tmp_path / "car.toml").write_text(text)
    # The likelihood alone: the slip and squat come before the bridging search (tested in
    # test_bridging, and by the tunes of test_tune, test_motion_classes and the README).
    result = tune(tmp_path / "car.toml", workers=1, objective="likelihood")
    f = result.config.filter
    why = {c.key: c.evidence for c in result.changes}
    print(f.nhc_slip_deg_per_mps2, f.nhc_pitch_deg_per_mps2, why)
    print(result.notes)
    # Measured -0.2513 (t -54) and 0.3496 (t 176); without slip 0.3497 and a slip of
    # -0.001 (t -0.3) not adopted. NHC switched on by the tuner (a ground vehicle).
    assert f.nhc
    assert abs(f.nhc_pitch_deg_per_mps2 - SQUAT) <= 0.02
    assert "vertical sd" in why["nhc_pitch_deg_per_mps2"]
    if slip:
        assert abs(f.nhc_slip_deg_per_mps2 - slip) <= 0.02
        assert "log-likelihood" in why["nhc_slip_deg_per_mps2"]
    else:
        assert f.nhc_slip_deg_per_mps2 == 0.0
        assert any(n.startswith("tyre slip not adopted") for n in result.notes)
