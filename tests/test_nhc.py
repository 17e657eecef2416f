"""Non-holonomic constraints: the simulated helicopter never slips sideways (its vertical
body velocity is not zero: it climbs level), so with the lateral constraint alone a MEMS
solution through a 45 s GNSS outage drifts less; the updates run only while moving and
outside rest periods."""

from __future__ import annotations

import numpy as np

from gnssins.config import FilterSection, LeverArmSection, OutputSection, ProcessConfig
from gnssins.process import run
from gnssins.sim import SimConfig, profile_errors, simulate
from gnssins.template import IMU_PROFILES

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
        upd = r.innovations[r.innovations[:, 1] == 5]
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
