"""``gnssins demo``: simulate a short helicopter flight, navigate free-inertial from the
true initial state, and report the drift against the exact truth — once on error-free
increments (what remains is the algorithm's own error) and once with the simulated
navigation-grade sensor errors (what an unaided IMU does)."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gnssins.deviation import state_deviation
from gnssins.io._util import atomic_file
from gnssins.nav import mechanize
from gnssins.sim import SimConfig, simulate, write_simulation

#: Demo flight: 20 min with 2 min rest at each end — take-off, two survey lines, a turn.
DEMO_DURATION_S = 1200.0
DEMO_REST_S = 120.0
#: Elapsed times (s from the start) at which the drift is tabulated.
REPORT_TIMES_S = (60.0, 300.0, 600.0, 900.0, 1200.0)


@dataclass(frozen=True)
class DriftRow:
    """Largest deviation from truth up to one elapsed time."""

    elapsed_s: float
    horizontal_m: float
    vertical_m: float
    velocity_mps: float
    roll_pitch_mgon: float
    heading_mgon: float


def drift_table(dev: np.ndarray, elapsed: np.ndarray, times: tuple[float, ...]) -> list[DriftRow]:
    """Maximum deviations up to each of ``times`` (s since start)."""
    rows = []
    for t in times:
        k = int(np.searchsorted(elapsed, t, side="right"))
        if k == 0:
            continue
        d = dev[:k]
        rows.append(
            DriftRow(
                elapsed_s=float(elapsed[k - 1]),
                horizontal_m=float(np.max(np.hypot(d[:, 0], d[:, 1]))),
                vertical_m=float(np.max(np.abs(d[:, 2]))),
                velocity_mps=float(np.max(np.linalg.norm(d[:, 3:6], axis=1))),
                roll_pitch_mgon=float(np.max(np.abs(d[:, 6:8]))),
                heading_mgon=float(np.max(np.abs(d[:, 8]))),
            )
        )
    return rows


def format_table(title: str, rows: list[DriftRow]) -> str:
    """A plain-text table of drift rows."""
    head = (
        f"{'elapsed s':>10} {'horiz m':>12} {'vert m':>12} {'vel m/s':>12} "
        f"{'roll/pitch mgon':>16} {'heading mgon':>13}"
    )
    lines = [title, head]
    for r in rows:
        lines.append(
            f"{r.elapsed_s:10.0f} {r.horizontal_m:12.3e} {r.vertical_m:12.3e} "
            f"{r.velocity_mps:12.3e} {r.roll_pitch_mgon:16.3e} {r.heading_mgon:13.3e}"
        )
    return "\n".join(lines)


def run_demo(
    out_dir: str | Path = "demo-out",
    duration_s: float = DEMO_DURATION_S,
    imu_rate_hz: float = 1000.0,
    seed: int = 1,
) -> str:
    """Runs the demo, writes its files into ``out_dir`` and returns the report text."""
    cfg = SimConfig(duration_s=duration_s, rest_s=DEMO_REST_S, imu_rate_hz=imu_rate_hz, seed=seed)
    t0 = time.perf_counter()
    sim = simulate(cfg)
    t_sim = time.perf_counter() - t0
    truth = sim.truth.state
    elapsed = truth[:, 0] - truth[0, 0]
    t0 = time.perf_counter()
    exact = mechanize(sim.imu_exact, truth[0])
    noisy = mechanize(sim.imu, truth[0])
    t_nav = (time.perf_counter() - t0) / 2
    rows_exact = drift_table(state_deviation(exact.state, truth), elapsed, REPORT_TIMES_S)
    rows_noisy = drift_table(state_deviation(noisy.state, truth), elapsed, REPORT_TIMES_S)
    n = sim.imu.shape[0]
    report = "\n\n".join(
        [
            f"gnssins demo: {duration_s:.0f} s helicopter flight, {n} IMU samples at "
            f"{imu_rate_hz:.0f} Hz, {len(sim.gnss)} GNSS epochs at {cfg.gnss_rate_hz:.0f} Hz "
            f"(simulated in {t_sim:.1f} s; free-inertial navigation {t_nav:.2f} s, "
            f"{n / t_nav / 1e6:.1f} M samples/s)",
            format_table(
                "Free-inertial drift from the true initial state, error-free IMU "
                "(the mechanization's own error):",
                rows_exact,
            ),
            format_table(
                "Free-inertial drift, navigation-grade IMU errors (no GNSS aiding yet):",
                rows_noisy,
            ),
        ]
    )
    out = Path(out_dir)
    write_simulation(sim, out, imu_format="npz")
    summary = {
        "config": cfg.to_dict(),
        "free_inertial_error_free": [r.__dict__ for r in rows_exact],
        "free_inertial_with_sensor_errors": [r.__dict__ for r in rows_noisy],
    }
    with atomic_file(out / "demo_summary.json") as t:
        t.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    with atomic_file(out / "demo_report.txt") as t:
        t.write_text(report + "\n", encoding="utf-8")
    return report
