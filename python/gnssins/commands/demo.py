"""``gnssins demo``: the paper's experiment on simulated data with exact truth.

A 2 h helicopter survey flight with 10 min rest at each end, a navigation-grade IMU at
1000 Hz whose turn-on biases are large enough to matter, GNSS at 5 Hz. The record is
processed by the 9-state filter (position, velocity, attitude errors only, forward),
tuned the way a user of a 9-state filter tunes it — white noise raised until it absorbs
the unmodelled biases, here by `gnssins tune`'s likelihood search on the first 30 min —
and by the 15-state filter (plus accelerometer biases and gyro drifts), forward, reverse
and smoothed; all are compared with the truth from the end of the alignment on: without the
bias states the deviations reach decimetres, with them they stay at millimetres (the
finding of the paper's Figs. 2 and 3), and smoothing halves them again. The
forward-minus-reverse separation, the quality check without truth, is reported too. The
mechanization alone is checked as well: free-inertial on the error-free increments.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from gnssins.config import ExportSection, ProcessConfig, SensorSection
from gnssins.io._util import atomic_dir, atomic_file
from gnssins.io.events import Events
from gnssins.io.trajectory import Trajectory, write_trajectory_csv
from gnssins.products.export import SensorTable, map_frame, sensor_table, write_table
from gnssins.run.deviation import state_deviation, wrap_angle
from gnssins.run.nav import mechanize
from gnssins.run.process import ProcessResult, run, separation_stats, summary
from gnssins.run.report import (
    Figure,
    Report,
    Table,
    plot_envelope,
    process_figures,
    pyplot,
    render,
    summary_table,
    timing_table,
    write_report,
)
from gnssins.sim import SimConfig, SimResult, filter_config, simulate
from gnssins.units import MGON

#: Turn-on biases of the demo IMU, 1 sigma per axis: navigation grade, but at the upper
#: end, so that leaving them out of the filter shows.
DEMO_ACCEL_BIAS_MICRO_G = 100.0
DEMO_GYRO_BIAS_DEG_PER_H = 0.01
#: Output (and comparison) every 10th IMU epoch: 100 Hz at 1000 Hz.
DEMO_DECIMATION = 10
#: Rest at each end (s) of flights of at least an hour; shorter demo flights rest a sixth
#: of their length.
PAPER_REST_S = 600.0
#: Free-inertial check on the error-free increments over the first seconds of flight.
FREE_INERTIAL_S = 600.0


@dataclass(frozen=True)
class DeviationStats:
    """RMS and maximum deviation from truth of one solution."""

    name: str
    horizontal_rms_m: float
    horizontal_max_m: float
    up_rms_m: float
    up_max_m: float
    velocity_rms_mps: float
    roll_rms_mgon: float
    pitch_rms_mgon: float
    heading_rms_mgon: float
    heading_max_mgon: float


def truth_at(sim: SimResult, times: np.ndarray) -> np.ndarray:
    """Truth rows at the given IMU epochs."""
    t = sim.truth.state
    i = np.clip(np.searchsorted(t[:, 0], times - 1e-9), 0, len(t) - 1)
    return t[i]


def deviation_stats(
    name: str, result: ProcessResult, sim: SimResult, traj: Trajectory | None = None
) -> DeviationStats:
    """Deviations of a solution (default: the result's final one) from truth after the
    end of the alignment."""
    st = (traj or result.trajectory).state
    dev = state_deviation(st, truth_at(sim, st[:, 0]))
    t_align = result.static_intervals[0][1] if len(result.static_intervals) else st[0, 0]
    d = dev[st[:, 0] > t_align]
    h = np.hypot(d[:, 0], d[:, 1])

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x**2)))

    return DeviationStats(
        name=name,
        horizontal_rms_m=rms(h),
        horizontal_max_m=float(h.max()),
        up_rms_m=rms(d[:, 2]),
        up_max_m=float(np.abs(d[:, 2]).max()),
        velocity_rms_mps=rms(np.linalg.norm(d[:, 3:6], axis=1)),
        roll_rms_mgon=rms(d[:, 6]),
        pitch_rms_mgon=rms(d[:, 7]),
        heading_rms_mgon=rms(d[:, 8]),
        heading_max_mgon=float(np.abs(d[:, 8]).max()),
    )


def format_stats(rows: list[DeviationStats]) -> str:
    """The comparison table."""
    head = (
        f"{'filter':<10} {'horiz rms':>10} {'horiz max':>10} {'up rms':>9} {'up max':>9} "
        f"{'vel rms':>9} {'roll rms':>9} {'pitch rms':>9} {'head rms':>9} {'head max':>9}"
    )
    units = (
        f"{'':<10} {'m':>10} {'m':>10} {'m':>9} {'m':>9} {'m/s':>9} {'mgon':>9} {'mgon':>9} "
        f"{'mgon':>9} {'mgon':>9}"
    )
    lines = [head, units]
    for r in rows:
        lines.append(
            f"{r.name:<10} {r.horizontal_rms_m:10.4f} {r.horizontal_max_m:10.4f} "
            f"{r.up_rms_m:9.4f} {r.up_max_m:9.4f} {r.velocity_rms_mps:9.5f} "
            f"{r.roll_rms_mgon:9.2f} {r.pitch_rms_mgon:9.2f} {r.heading_rms_mgon:9.2f} "
            f"{r.heading_max_mgon:9.2f}"
        )
    return "\n".join(lines)


#: The 9-state filter's noise is tuned on this first part of the record (s).
DEMO_TUNE_S = 1800.0


def tuned_nine_state(
    cfg: SimConfig, sim: SimResult, decimation: int
) -> tuple[ProcessConfig, float, str]:
    """The 9-state configuration with its noise tuned (:func:`gnssins.tuning.tune.tune_noise`)
    on the first :data:`DEMO_TUNE_S` of the record, the seconds it took and what
    changed."""
    from gnssins.tuning.tune import toml_value, tune_noise

    t0 = time.perf_counter()
    given = filter_config(cfg, [], decimation, smooth="off")
    end = float(sim.imu[0, 0]) + DEMO_TUNE_S
    k = int(np.searchsorted(sim.imu[:, 0], end))
    gnss = sim.gnss.subset(sim.gnss.time_s < end - 1.0)
    tuned, changes = tune_noise(given, sim.imu[:k], gnss, workers=os.cpu_count() or 1)
    text = ", ".join(f"{c.key} {toml_value(c.old)} -> {toml_value(c.new)}" for c in changes)
    return tuned, time.perf_counter() - t0, text or "nothing changed"


def run_demo(
    out_dir: str | Path = "demo-out",
    duration_s: float = 7200.0,
    imu_rate_hz: float = 1000.0,
    seed: int = 1,
) -> str:
    """Runs the demo, writes its files into ``out_dir`` and returns the report text."""
    rest = PAPER_REST_S if duration_s >= 3600.0 else duration_s / 6.0
    cfg = SimConfig(
        duration_s=duration_s,
        rest_s=rest,
        imu_rate_hz=imu_rate_hz,
        seed=seed,
        accel_bias_sd_micro_g=DEMO_ACCEL_BIAS_MICRO_G,
        gyro_bias_sd_deg_per_h=DEMO_GYRO_BIAS_DEG_PER_H,
        events_hz=DEMO_EVENTS_HZ,
    )
    t0 = time.perf_counter()
    sim = simulate(cfg)
    t_sim = time.perf_counter() - t0
    n = sim.imu.shape[0]
    decimation = max(1, round(imu_rate_hz / 100.0))

    # The mechanization alone: free-inertial on error-free increments from the truth.
    k = min(n, int(FREE_INERTIAL_S * imu_rate_hz) + 1)
    free = mechanize(sim.imu_exact[:k], sim.truth.state[0])
    dev = state_deviation(free.state, sim.truth.state[:k])
    free_pos = float(np.max(np.linalg.norm(dev[:, :3], axis=1)))
    free_att = float(np.max(np.abs(dev[:, 6:9])))

    c15 = filter_config(cfg, ["accel_bias", "gyro_drift"], decimation)
    c9, t_tune, tuned_text = tuned_nine_state(cfg, sim, decimation)
    results: dict[str, ProcessResult] = {
        "9-state": run(c9, sim.imu, sim.gnss),
        "15-state": run(c15, sim.imu, sim.gnss),
    }
    r15 = results["15-state"]
    stats = [
        deviation_stats("9 fwd", results["9-state"], sim),
        deviation_stats("15 fwd", r15, sim, r15.forward),
    ]
    if r15.reverse is not None:
        stats.append(deviation_stats("15 rev", r15, sim, r15.reverse))
    if r15.smoothed:
        stats.append(deviation_stats("15 smooth", r15, sim))
    al = r15.alignment
    lines = [
        f"gnssins demo: {duration_s:.0f} s helicopter survey flight, {rest:.0f} s rest at each "
        f"end; {n} IMU samples at {imu_rate_hz:.0f} Hz (turn-on biases sd "
        f"{DEMO_ACCEL_BIAS_MICRO_G:.0f} micro-g, {DEMO_GYRO_BIAS_DEG_PER_H} deg/h), "
        f"{len(sim.gnss)} GNSS epochs at {cfg.gnss_rate_hz:.0f} Hz "
        f"(sd {cfg.gnss_sigma_horizontal_m} m / {cfg.gnss_sigma_vertical_m} m); "
        f"simulated in {t_sim:.1f} s",
        "",
        f"Mechanization alone, error-free IMU, first {k / imu_rate_hz:.0f} s free-inertial: "
        f"max position error {free_pos:.2e} m, attitude {free_att:.2e} mgon",
        "",
        f"9-state filter tuned in {t_tune:.1f} s on the first {DEMO_TUNE_S / 60:.0f} min "
        f"(the innovation likelihood): {tuned_text}",
        "",
        "Deviation from truth after the alignment:",
        format_stats(stats),
        "",
    ]
    sep = r15.separation()
    if sep is not None:
        s = separation_stats(sep)
        lines += [
            "15-state forward minus reverse (the quality check without truth; the smoothed "
            "error is at most half of it, RMS):",
            f"  horizontal RMS {s['horizontal_m']['rms']:.4f} m "
            f"(max {s['horizontal_m']['max']:.4f}), "
            f"up RMS {s['down_m']['rms']:.4f} m, roll {s['roll_mgon']['rms']:.2f}, pitch "
            f"{s['pitch_mgon']['rms']:.2f}, heading {s['heading_mgon']['rms']:.2f} mgon RMS",
            "",
        ]
    for name, r in results.items():
        rej = r.rejections()
        n_rej = int(np.sum(rej[:, 1] == 0)) if len(rej) else 0
        lines.append(
            f"{name}: {'forward + reverse + smoothing' if r.smoothed else 'forward'} "
            f"{r.seconds:.2f} s, {n_rej} GNSS epochs rejected"
        )
    if al.aligned_euler is not None and al.aligned_sd is not None:
        true_att = truth_at(sim, np.array([al.aligned_time]))[0, 7:10]
        err = wrap_angle(al.aligned_euler - true_att) / MGON
        sd = al.aligned_sd / MGON
        lines.append(
            "15-state alignment at the end of the first rest: error roll "
            f"{err[0]:.1f}, pitch {err[1]:.1f}, heading {err[2]:.1f} mgon "
            f"(filter sd {sd[0]:.1f}, {sd[1]:.1f}, {sd[2]:.1f} mgon)"
        )
    camera, camera_text = camera_check(sim, r15)
    lines += ["", camera_text]
    report = "\n".join(lines)
    timings = {
        "simulation": t_sim,
        "tuning the 9-state filter": t_tune,
        **{f"{k} filter": r.seconds for k, r in results.items()},
    }

    with atomic_dir(out_dir) as tmp:
        write_trajectory_csv(tmp / "forward_9state.csv", results["9-state"].forward)
        write_trajectory_csv(tmp / "forward_15state.csv", r15.forward)
        if r15.reverse is not None:
            write_trajectory_csv(tmp / "reverse_15state.csv", r15.reverse)
        write_trajectory_csv(tmp / "smoothed_15state.csv", r15.trajectory)
        step = max(1, round(imu_rate_hz / 10.0))
        write_trajectory_csv(tmp / "truth.csv", Trajectory(state=sim.truth.state[::step]))
        with atomic_file(tmp / "demo_summary.json") as t:
            content = {"config": cfg.to_dict(), "deviations": [asdict(s) for s in stats]}
            t.write_text(json.dumps(content, indent=2) + "\n", encoding="utf-8")
        write_table(tmp / "camera.csv", camera, "csv")
        with atomic_file(tmp / "demo_report.txt") as t:
            t.write_text(report + "\n", encoding="utf-8")
        t0 = time.perf_counter()
        gate = c15.filter.innovation_gate
        figures = [side_by_side_figure(results, sim), *process_figures(r15, gate)]
        timings["report plots"] = time.perf_counter() - t0
        page = Report(
            title="gnssins demo: the paper's experiment on a simulated flight",
            subtitle=lines[0],
            tables=[
                stats_table(stats),
                summary_table(summary(r15)),
                timing_table(timings),
            ],
            figures=figures,
            texts={"Demo report": report, "Simulation": json.dumps(cfg.to_dict(), indent=2)},
        )
        write_report(tmp, page)
    return report


#: The demo's camera: exposures per second, and where it sits (DESIGN.md "Sensors").
DEMO_EVENTS_HZ = 1.0
DEMO_CAMERA = SensorSection(
    name="camera", kind="camera", lever_arm_m=(0.45, -0.15, 0.35), boresight_deg=(0.8, -1.2, 90.5)
)


def camera_check(sim: SimResult, result: ProcessResult) -> tuple[SensorTable, str]:
    """The camera's exterior orientation at the simulated exposures (UTM, ellipsoidal
    heights) from the smoothed solution, against the same from the exact truth; one line
    of the report."""
    ev = sim.events
    names = [str(i + 1) for i in range(len(ev))]
    events = Events(time_s=ev.time.copy(), names=names, source="text")
    first = result.trajectory.state[0]
    frame = map_frame(ExportSection(), float(first[1]), float(first[2]), None)
    got = sensor_table(result.trajectory, events, DEMO_CAMERA, frame)
    true = sensor_table(ev, events, DEMO_CAMERA, frame)
    d_pos = got.enh - true.enh
    d_opk = wrap_angle(got.opk - true.opk)
    assert got.sd_enh is not None and got.sd_opk is not None
    z_pos = np.sqrt(np.mean((d_pos / got.sd_enh) ** 2))
    z_opk = np.sqrt(np.mean((d_opk / got.sd_opk) ** 2))
    rms = np.sqrt(np.mean(d_pos**2, axis=0)) * 1000.0
    rms_opk = np.sqrt(np.mean(d_opk**2, axis=0)) / MGON
    text = (
        f"Camera exterior orientation at {len(ev)} exposures ({frame.crs}, lever arm "
        f"{list(DEMO_CAMERA.lever_arm_m)} m, boresight {list(DEMO_CAMERA.boresight_deg)} deg) "
        f"against the truth: RMS easting {rms[0]:.1f}, northing {rms[1]:.1f}, height "
        f"{rms[2]:.1f} mm; omega {rms_opk[0]:.2f}, phi {rms_opk[1]:.2f}, kappa {rms_opk[2]:.2f} "
        f"mgon; rms(error/sd) position {z_pos:.2f}, angles {z_opk:.2f} (camera.csv)"
    )
    return got, text


def stats_table(rows: list[DeviationStats]) -> Table:
    """The deviation statistics as a report table."""
    cols = (
        "solution",
        "horizontal RMS / max (cm)",
        "up RMS / max (cm)",
        "velocity RMS (mm/s)",
        "roll RMS (mgon)",
        "pitch RMS (mgon)",
        "heading RMS / max (mgon)",
    )
    body = [
        [
            r.name,
            f"{r.horizontal_rms_m * 100:.2f} / {r.horizontal_max_m * 100:.2f}",
            f"{r.up_rms_m * 100:.2f} / {r.up_max_m * 100:.2f}",
            f"{r.velocity_rms_mps * 1000:.2f}",
            f"{r.roll_rms_mgon:.2f}",
            f"{r.pitch_rms_mgon:.2f}",
            f"{r.heading_rms_mgon:.2f} / {r.heading_max_mgon:.2f}",
        ]
        for r in rows
    ]
    return Table("Deviation from truth after the alignment", cols, body)


def side_by_side_figure(results: dict[str, ProcessResult], sim: SimResult) -> Figure:
    """The paper's Figs. 2-3 for both filters: deviation from truth of the 9-state
    forward solution (left) and of the 15-state smoothed one (right)."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for c, (name, r) in enumerate(results.items()):
        st = r.trajectory.state
        dev = state_deviation(st, truth_at(sim, st[:, 0]))
        x = st[:, 0] - st[0, 0]
        for j, comp in ((0, "north"), (1, "east"), (2, "up")):
            sign = -1.0 if comp == "up" else 1.0
            plot_envelope(axes[0, c], x, sign * dev[:, j] * 100.0, lw=0.8, label=comp)
        for j, comp in ((6, "roll"), (7, "pitch"), (8, "heading")):
            plot_envelope(axes[1, c], x, dev[:, j], lw=0.8, label=comp)
        kind = "smoothed" if r.smoothed else "forward"
        axes[0, c].set_title(f"{name} filter, {kind}")
        axes[0, c].set_ylabel("position deviation (cm)")
        axes[1, c].set_ylabel("attitude deviation (mgon)")
        axes[1, c].set_xlabel(f"time since {st[0, 0]:.1f} s GPS (s)")
        for ax in axes[:, c]:
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper right", fontsize="small")
    fig.tight_layout()
    return Figure(
        "nine_vs_fifteen",
        "9-state vs 15-state: deviation from truth",
        "Left: without the bias states, the white noise tuned to absorb the unmodelled "
        "accelerometer biases and gyro drifts: centimetres in position (the raised noise "
        "lets the GNSS noise through), roll and pitch offset by the biases (7-10 mgon), "
        "the heading stepping in every turn; untuned, the paper's Figs. 2-3 show "
        "decimetres. Right: with the bias states, smoothed, millimetres and below a mgon "
        "in roll and pitch. Note the different scales.",
        render(fig),
    )
