"""In-motion alignment with tactical- and MEMS-grade IMUs (gyros that cannot
gyrocompass): simulated flights starting at headings all round the compass, processed
with the profiles of `gnssins init` and `[alignment] mode = "auto"`.

Acceptance: the forward heading within 0.05 deg (tactical) / 0.5 deg (MEMS) from 60 s
after the vehicle starts to move (checked over the following minute); the smoothed
trajectory with position RMS <= 2 cm, roll/pitch RMS <= 0.01 / 0.05 deg, heading RMS
<= 0.03 / 0.3 deg, and rms(error / sigma) within 0.6-1.5 for position, velocity, roll,
pitch and heading."""

from __future__ import annotations

import numpy as np
import pytest

from gnssins.config import (
    IMU_PROFILES,
    FilterSection,
    LeverArmSection,
    OutputSection,
    ProcessConfig,
    StaticDetectionSection,
)
from gnssins.run.deviation import state_deviation
from gnssins.run.measurements import kind_code
from gnssins.run.process import ProcessResult, run, summary
from gnssins.sim import SimConfig, SimResult, profile_errors, simulate
from gnssins.units import DEG, MGON

from .test_filter import rms

#: grade -> (forward heading after 60 s of motion, smoothed roll/pitch RMS, smoothed
#: heading RMS), deg.
BOUNDS = {"tactical": (0.05, 0.01, 0.03), "mems": (0.5, 0.05, 0.3)}


def fly(grade: str, heading: float, seed: int, scale_factors: bool = False) -> SimResult:
    return simulate(
        SimConfig(
            duration_s=1800.0,
            rest_s=120.0,
            imu_rate_hz=100.0,
            seed=seed,
            initial_heading_deg=heading,
            **profile_errors(grade, scale_factors),
        )
    )


def process(grade: str, sim: SimResult, states: list[str]) -> ProcessResult:
    cfg = ProcessConfig(
        imu=IMU_PROFILES[grade],
        lever_arm=LeverArmSection(antenna_m=sim.config.lever_arm_m),
        filter=FilterSection(states=states),
        output=OutputSection(decimation=10),
    )
    return run(cfg, sim.imu, sim.gnss)


def deviation(traj, sim: SimResult) -> np.ndarray:
    st, tr = traj.state, sim.truth.state
    return state_deviation(st, tr[np.searchsorted(tr[:, 0], st[:, 0] - 1e-9)])


@pytest.mark.parametrize(
    ("grade", "heading", "seed", "scale"),
    [
        ("tactical", 0.0, 1, False),
        ("tactical", 137.0, 2, False),
        ("tactical", 359.7, 3, False),
        ("mems", 45.0, 4, False),
        ("mems", 225.0, 5, False),
        ("mems", 300.0, 6, True),
    ],
)
def test_in_motion_alignment_converges_and_the_smoothed_trajectory_is_honest(
    grade, heading, seed, scale
):
    sim = fly(grade, heading, seed, scale)
    states = ["accel_bias", "gyro_drift"] + (["accel_scale", "gyro_scale"] if scale else [])
    r = process(grade, sim, states)
    head_bound, tilt_bound, smooth_head_bound = BOUNDS[grade]
    # auto chose the in-motion alignment for both passes, from the GNSS course.
    assert r.alignment.method == "in_motion" and r.smoothed
    assert r.reverse_alignment is not None and r.reverse_alignment.method == "in_motion"
    a = r.alignment
    assert a.motion_window is not None and a.motion_speed_mps is not None
    assert a.motion_speed_mps >= 5.0
    tr = sim.truth.state
    speed = np.linalg.norm(tr[:, 4:7], axis=1)
    t_motion = tr[np.argmax(speed > 0.5), 0]
    # Forward heading from 60 s after the start of the motion, for a minute.
    fwd = r.forward
    d = deviation(fwd, sim)
    t = fwd.time
    w = (t >= t_motion + 60.0) & (t <= t_motion + 120.0)
    head_err = np.abs(d[w, 8]) * MGON / DEG
    print(f"{grade} {heading}: forward heading error after 60 s max {head_err.max():.4f} deg")
    assert head_err.max() <= head_bound
    # The summary reports the convergence; its sigma after 60 s covers the error.
    al = summary(r)["alignment"]
    print({k: v for k, v in al.items() if k.startswith(("converged", "heading_sd"))})
    assert al["method"] == "in_motion" and al["converged_after_s"] <= 60.0
    assert al["motion_start_s"] == pytest.approx(t_motion, abs=2.0)
    assert head_err.max() <= 3.0 * al["heading_sd_60s_deg"] + 0.01
    # The smoothed trajectory.
    s = r.trajectory
    assert s.sd is not None
    d = deviation(s, sim)
    pos = rms(np.linalg.norm(d[:, 0:3], axis=1))
    roll, pitch, hdg = (rms(d[:, k]) * MGON / DEG for k in (6, 7, 8))
    ratio = {
        "position": rms(d[:, 0:3] / s.sd[:, 0:3]),
        "velocity": rms(d[:, 3:6] / s.sd[:, 3:6]),
        **{
            n: rms(d[:, k] * MGON / s.sd[:, k])
            for n, k in (("roll", 6), ("pitch", 7), ("heading", 8))
        },
    }
    print(
        f"smoothed: position {pos:.4f} m, roll {roll:.4f}, pitch {pitch:.4f}, heading {hdg:.4f} deg"
    )
    print("rms(err/sd)", {k: round(v, 2) for k, v in ratio.items()})
    assert pos <= 0.02
    assert roll <= tilt_bound and pitch <= tilt_bound and hdg <= smooth_head_bound
    for name, v in ratio.items():
        assert 0.6 <= v <= 1.5, (name, v)


def test_navigation_grade_auto_still_gyrocompasses():
    sim = simulate(SimConfig(duration_s=900.0, rest_s=100.0, imu_rate_hz=100.0, seed=3))
    r = process("navigation", sim, ["accel_bias", "gyro_drift"])
    assert r.alignment.method == "static" and r.alignment.motion_window is None
    assert r.reverse_alignment is not None and r.reverse_alignment.method == "static"


def test_a_track_that_never_moves_straight_is_refused():
    """A MEMS record whose GNSS never moves fast enough: the in-motion alignment names
    the speed and window it could not find."""
    sim = simulate(
        SimConfig(
            duration_s=1800.0,
            rest_s=120.0,
            imu_rate_hz=50.0,
            window_end_s=125.0,
            seed=1,
            **profile_errors("mems"),
        )
    )
    from gnssins.errors import InputError

    with pytest.raises(InputError, match=r"never moves faster than 5\.0 m/s.*4\.0 s"):
        process("mems", sim, ["accel_bias", "gyro_drift"])


def dual_antenna(sim: SimResult, sd_deg: float, rate_hz: float = 1.0) -> np.ndarray:
    """Headings of a dual-antenna receiver: the true body heading with white noise."""
    tr = sim.truth.state
    t = np.arange(tr[0, 0], tr[-1, 0], 1.0 / rate_hz)
    i = np.searchsorted(tr[:, 0], t - 1e-9)
    rng = np.random.default_rng(sim.config.seed + 100)
    return np.column_stack(
        [t, tr[i, 9] + rng.normal(0.0, sd_deg * DEG, t.size), np.full(t.size, sd_deg * DEG)]
    )


def test_dual_antenna_heading_aligns_a_mems_imu_at_rest():
    """With a dual-antenna heading (0.2 deg at 1 Hz) the MEMS IMU is aligned in the first
    rest already, and the heading stays near the measurement's accuracy throughout."""
    sim = fly("mems", 200.0, 7)
    states = ["accel_bias", "gyro_drift"]
    cfg = ProcessConfig(
        imu=IMU_PROFILES["mems"],
        lever_arm=LeverArmSection(antenna_m=sim.config.lever_arm_m),
        filter=FilterSection(states=states),
        output=OutputSection(decimation=10),
    )
    heading = dual_antenna(sim, 0.2)
    r = run(cfg, sim.imu, sim.gnss, heading=heading)
    without = process("mems", sim, states)
    assert r.alignment.method == "dual_antenna"
    assert r.reverse_alignment is not None and r.reverse_alignment.method == "dual_antenna"
    al = r.alignment
    assert (
        al.aligned_time is not None and al.aligned_euler is not None and al.aligned_sd is not None
    )
    tr = sim.truth.state
    true = tr[np.searchsorted(tr[:, 0], al.aligned_time - 1e-9), 9]
    err = abs((al.aligned_euler[2] - true + np.pi) % (2 * np.pi) - np.pi)
    print(
        f"heading at the end of the rest: error {err / DEG:.3f} deg, "
        f"sd {al.aligned_sd[2] / DEG:.3f}"
    )
    assert err <= 3 * al.aligned_sd[2] and al.aligned_sd[2] <= 0.2 * DEG
    d, d0 = deviation(r.trajectory, sim), deviation(without.trajectory, sim)
    hdg, hdg0 = rms(d[:, 8]) * MGON / DEG, rms(d0[:, 8]) * MGON / DEG
    ratio = rms(d[:, 8] * MGON / r.trajectory.sd[:, 8])
    print(
        f"smoothed heading RMS {hdg:.4f} deg (without the antenna {hdg0:.4f}); err/sd {ratio:.2f}"
    )
    assert hdg < hdg0 and 0.6 <= ratio <= 1.5
    inn = r.innovations[r.innovations[:, 1] == kind_code("heading")]
    assert len(inn) >= 0.95 * len(heading) and np.mean(inn[:, 9]) > 0.99


def test_heading_file_is_read_with_the_baseline_offset(tmp_path):
    from gnssins.errors import FileFormatError
    from gnssins.run.inputs import read_heading

    f = tmp_path / "heading.txt"
    f.write_text("# t heading sd\n100.0 90.5 0.2\n101.0 359.0 0.2\n", encoding="utf-8")
    h = read_heading(f, offset_deg=90.0)
    assert h[:, 0].tolist() == [100.0, 101.0]
    assert np.allclose(h[:, 1] / DEG, [0.5, 269.0]) and np.allclose(h[:, 2] / DEG, 0.2)
    f.write_text("100.0 90.5 0.2\n100.0 91.0 0.2\n", encoding="utf-8")
    with pytest.raises(FileFormatError, match="line 2: time does not increase"):
        read_heading(f)
    f.write_text("100.0 90.5 0\n", encoding="utf-8")
    with pytest.raises(FileFormatError, match="line 1: standard deviation must be positive"):
        read_heading(f)


def test_a_large_gyro_drift_is_measured_in_the_starting_rest():
    """A MEMS gyro with a turn-on drift of hundreds of deg/h: carried from the motion
    window back over the 2 min rest unmeasured, the start heading would be off by the drift
    times that span (tens of degrees). Measured in the rest, the forward heading there is
    within three sigma and two degrees of the truth."""
    imu = IMU_PROFILES["mems"].model_copy(update={"gyro_bias_sd_deg_per_h": 600.0})
    errors = profile_errors("mems") | {"gyro_bias_sd_deg_per_h": 600.0}
    sim = simulate(SimConfig(duration_s=600.0, rest_s=120.0, imu_rate_hz=100.0, seed=8, **errors))
    cfg = ProcessConfig(
        imu=imu,
        lever_arm=LeverArmSection(antenna_m=sim.config.lever_arm_m),
        output=OutputSection(decimation=10),
        # The rest's mean rate is the drift (up to 0.2 deg/s here): above the detector's
        # default steady-rotation threshold (0.11 deg/s), so widened as for such a gyro.
        static_detection=StaticDetectionSection(gyro_sd_deg_per_s=0.5),
    )
    r = run(cfg, sim.imu, sim.gnss)
    assert r.alignment.method == "in_motion" and r.alignment.motion_window is not None
    assert r.alignment.interval is not None  # levelled (and the drift measured) at rest
    span = r.alignment.motion_window[0] - sim.imu[0, 0]
    drift_z = sim.gyro_drift[0, 2]
    d = deviation(r.forward, sim)
    t = r.forward.state[:, 0] - sim.imu[0, 0]
    rest = (t > 5.0) & (t < 100.0)
    err = d[rest, 8] * 0.0009  # mgon -> deg
    sd = r.forward.sd[rest, 8] / DEG
    print(
        f"true z drift {drift_z / DEG * 3600:.0f} deg/h over {span:.0f} s: unmeasured "
        f"{abs(drift_z) * span / DEG:.1f} deg; measured: error {np.abs(err).max():.3f} deg, "
        f"sd {sd.mean():.3f}"
    )
    assert abs(drift_z) * span / DEG > 10.0
    # What is left is the motion alignment's own heading error (its sigma 2 deg).
    assert np.abs(err).max() < 2.0 and np.all(np.abs(err) < 3.0 * sd)


def test_a_slow_track_aligns_in_its_own_best_window():
    """A MEMS IMU on a vehicle at 1.4 m/s (a walking pace) with a turn every minute:
    nothing is 5 m/s fast for 4 s, so both passes align in the track's own best window
    (the core's motion docs) and say so; the smoothed heading is then as good as on a
    fast track (measured 2026-12-20: 0.09 deg RMS; position 5 mm) and honest."""
    sim = simulate(
        SimConfig(
            vehicle="car",
            duration_s=600.0,
            rest_s=60.0,
            speed_mps=1.4,
            bank_deg=1.0,
            line_s=60.0,
            imu_rate_hz=100.0,
            seed=3,
            **profile_errors("mems"),
        )
    )
    r = process("mems", sim, ["accel_bias", "gyro_drift"])
    from gnssins.run.process import own_window_notes

    for a in (r.alignment, r.reverse_alignment):
        assert a is not None and a.method == "in_motion"
        assert a.motion_speed_mps is not None and 1.2 < a.motion_speed_mps < 1.5
    cfg = ProcessConfig(imu=IMU_PROFILES["mems"])
    notes = own_window_notes(cfg, r)
    assert len(notes) == 2 and "track's own best window" in notes[0], notes
    d = deviation(r.trajectory, sim)
    s = r.trajectory
    assert s.sd is not None
    hdg = rms(d[:, 8]) * MGON / DEG
    pos = rms(np.linalg.norm(d[:, 0:3], axis=1))
    ratio = rms(d[:, 8] * MGON / s.sd[:, 8])
    print(
        f"slow track: heading {hdg:.3f} deg RMS, position {pos:.4f} m, heading err/sd {ratio:.2f}"
    )
    assert hdg <= 0.3 and pos <= 0.02 and 0.5 <= ratio <= 1.5
