"""The main job: read the inputs, run the filter (forward, reverse, smoothed) in the
core, write the products.

``run(config, imu, gnss)`` returns a :class:`ProcessResult` of arrays;
``process_file(path)`` reads a TOML config and writes the output folder.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from gnssins import _core
from gnssins.config import (
    ESTIMATE_LEFT,
    MAX_WITHHOLD_WINDOWS,
    OutputSection,
    ProcessConfig,
    load_config,
)
from gnssins.errors import FileFormatError, InputError
from gnssins.gnss import raw as gnss_raw
from gnssins.io._util import atomic_dir, atomic_file, write_csv
from gnssins.io.export import write_kml, write_trajectory_ecef_csv, write_trajectory_utm_csv
from gnssins.io.gnss import GnssPositions, satellite_name
from gnssins.io.trajectory import Trajectory, write_trajectory_csv
from gnssins.products import export as sensor_export
from gnssins.run import report, withhold
from gnssins.run.compare import compare, read_any_trajectory
from gnssins.run.deviation import COMPONENTS
from gnssins.run.inputs import read_recording, vehicle_imu
from gnssins.run.measurements import MEASUREMENT_KINDS, RANGE_KINDS, kind_code
from gnssins.run.quality import clock_check, judge, span_diagnosis
from gnssins.run.result import Alignment, ProcessResult
from gnssins.units import DEG, DEG_PER_H, MGON, MICRO_G


def _alignment(p: dict[str, Any]) -> Alignment:
    coarse, aligned, motion = p["coarse"], p["aligned"], p["motion"]
    return Alignment(
        method=p["method"],
        motion_window=None if motion is None else tuple(motion["window"]),
        motion_speed_mps=None if motion is None else float(motion["speed_mps"]),
        motion_euler=None if motion is None else motion["euler"],
        motion_sd=None if motion is None else motion["sd_euler"],
        motion_slowest_mps=None if motion is None else float(motion["slowest_mps"]),
        motion_turn_rad=None if motion is None else float(motion["turn_rad"]),
        motion_own=motion is not None and bool(motion["own"]),
        coarse_euler=None if coarse is None else coarse["euler"],
        coarse_sd=None if coarse is None else coarse["sd_euler"],
        interval=None if coarse is None else tuple(coarse["interval"]),
        aligned_time=None if aligned is None else float(aligned["state"][0]),
        aligned_euler=None if aligned is None else aligned["state"][7:10],
        aligned_sd=None if aligned is None else aligned["sd_euler"],
    )


def _trajectory(p: dict[str, Any]) -> Trajectory:
    sd = p["sd"]
    return Trajectory(state=p["state"], sd=np.column_stack([sd[:, 0:6], p["sd_euler"]]))


def gnss_array(g: GnssPositions, sd_scale: float = 1.0, sd_floor_m: float = 0.0) -> np.ndarray:
    """The (m, 10) layout of the core: time, lat, lon (rad), height, sd n/e/u (m),
    covariance north-east, east-down, down-north (m^2). The sigmas used are
    ``sqrt((sd_scale sd)^2 + sd_floor_m^2)`` (``[input] gnss_sd_scale``,
    ``gnss_sd_floor_m``), the covariances scaled by ``sd_scale^2``."""
    if g.cov_neu_m2 is None:
        off = np.zeros((len(g), 3))
    else:
        # [ne, eu, un] in north-east-up -> [ne, ed, dn] in north-east-down.
        off = g.cov_neu_m2 * [sd_scale**2, -(sd_scale**2), -(sd_scale**2)]
    sd = np.hypot(sd_scale * g.sd_neu_m, sd_floor_m)
    return np.ascontiguousarray(
        np.column_stack([g.time_s, g.lat_rad, g.lon_rad, g.height_m, sd, off])
    )


def check_gnss(g: GnssPositions, source: str) -> None:
    """Refuses duplicate epochs and non-positive sigma with the epoch named."""
    d = np.flatnonzero(np.diff(g.time_s) <= 0)
    if d.size:
        i = int(d[0]) + 1
        raise InputError(f"{source}: duplicate or decreasing GNSS epoch {i} at {g.time_s[i]} s")
    bad = np.flatnonzero(np.any(g.sd_neu_m <= 0, axis=1))
    if bad.size:
        raise InputError(f"{source}: GNSS epoch {int(bad[0])} has a non-positive sigma")


def run(
    config: ProcessConfig,
    imu: np.ndarray,
    gnss: GnssPositions,
    gnss_velocity: np.ndarray | None = None,
    gnss_source: str = "gnss",
    sbet: str | Path | None = None,
    smrmsg: str | Path | None = None,
    progress: Callable[[str, int, int], object] | None = None,
    heading: np.ndarray | None = None,
    baro: np.ndarray | None = None,
    scanners: Sequence[tuple[Path, Path, Sequence[float], Sequence[float]]] = (),
    events: np.ndarray | None = None,
    ranges: dict[str, Any] | None = None,
) -> ProcessResult:
    """Runs the filter on arrays: the forward pass and, unless ``[filter] smooth = "off"``,
    the reverse pass and the smoothed combination ("auto" falls back to the forward
    solution, with the reason in ``smoothing_note``, when the reverse pass cannot start).

    ``imu`` is (n, 7) as for :func:`gnssins.mechanize`; ``gnss_velocity`` optionally
    (k, 7): time, vn, ve, vd (m/s), sd north/east/down (m/s); ``heading`` optionally
    (j, 3): time, body heading (rad), sd (rad) of a dual-antenna receiver; ``baro``
    optionally (b, 3): time, barometric height (m), sd (m), with the settings of
    ``[baro]`` (a bias state joins the layout). The arrays of the result
    are at the ``[output] decimation``; with ``sbet`` / ``smrmsg`` the final solution is
    also written there at every IMU epoch / every ``smrmsg_interval_s`` while the filter
    runs (:mod:`gnssins.io.sbet`), and with them each of ``scanners`` (SBET path, smrmsg
    path, lever arm m, boresight rad) carried to the scanner, and the records around each
    of ``events`` (GPS s) are kept in ``event_records``. ``ranges`` (tight coupling,
    :func:`gnssins.gnss.raw.tight_ranges`) puts each satellite's pseudorange and range
    rate into the filter in place of the GNSS positions, which then only align and start
    the passes. ``progress(pass, done,
    total)`` is called about every 1 % of each pass ("forward", "reverse"); an exception
    it raises stops the run."""
    check_gnss(gnss, gnss_source)
    scale = (
        (1.0, 0.0)
        if config.input is None
        else (
            config.input.gnss_sd_scale,
            config.input.gnss_sd_floor_m,
        )
    )
    g = gnss_array(gnss, *scale)
    if len(g) and imu.shape[0] >= 2 and (g[-1, 0] < imu[0, 0] or g[0, 0] > imu[-1, 0]):
        why = span_diagnosis((imu[0, 0], imu[-1, 0]), (g[0, 0], g[-1, 0]))
        raise InputError(
            f"{gnss_source}: GNSS epochs {g[0, 0]:.3f}..{g[-1, 0]:.3f} s lie outside the IMU "
            f"record {imu[0, 0]:.3f}..{imu[-1, 0]:.3f} s{why}"
        )
    try:
        core_cfg = config.to_core()
    except ValueError as e:
        raise InputError(str(e)) from None
    imu_c = np.ascontiguousarray(imu, dtype=float)
    if imu_c.ndim == 2 and imu_c.shape[0] >= 2:
        core_cfg["decimation"] = config.output.decimation_for(imu_c[:, 0])
    vel_c = None if gnss_velocity is None else np.ascontiguousarray(gnss_velocity, dtype=float)
    binary = {
        "sbet": sbet,
        "smrmsg": smrmsg,
        "smrmsg_interval_s": config.output.smrmsg_interval_s,
        "progress": progress,
        "heading": None if heading is None else np.ascontiguousarray(heading, dtype=float),
        "scanners": [(a, b, list(map(float, c)), list(map(float, d))) for a, b, c, d in scanners],
        "events": [] if events is None else [float(t) for t in events],
        "baro": None if baro is None or not len(baro) else np.ascontiguousarray(baro, dtype=float),
        "ranges": ranges,
    }
    if binary["baro"] is not None:
        core_cfg["baro"] = config.baro.to_core()
    t0 = time.perf_counter()
    note = None
    try:
        d = _core.run_filter(imu_c, g, vel_c, core_cfg, **binary)
    except InputError as e:
        if config.filter.smooth != "auto" or not core_cfg["smooth"]:
            raise
        # The reverse pass could not start (e.g. no rest at the end): forward only. Both
        # passes are prepared before either runs, so this costs no filter time.
        note = f"smoothing skipped: {e}"
        d = _core.run_filter(imu_c, g, vel_c, {**core_cfg, "smooth": False}, **binary)
    seconds = time.perf_counter() - t0
    fwd, rev, smo = d["forward"], d["reverse"], d["smoothed"]
    final = smo if smo is not None else fwd
    return ProcessResult(
        trajectory=_trajectory(final),
        forward=_trajectory(fwd),
        reverse=None if rev is None else _trajectory(rev),
        smoothed=smo is not None,
        smoothing_note=note,
        state_sd=final["sd"],
        state_names=list(d["state_names"]),
        imu_errors=final["correction"],
        innovations=fwd["innovations"],
        reverse_innovations=np.zeros((0, 15)) if rev is None else rev["innovations"],
        static_intervals=fwd["static_intervals"],
        alignment=_alignment(fwd),
        reverse_alignment=None if rev is None else _alignment(rev),
        gnss_outside=int(fwd["gnss_outside"]),
        seconds=seconds,
        decimation=int(core_cfg["decimation"]),
        lever_arm_b=tuple(core_cfg["lever_arm_b_m"]),
        spilled_bytes=int(d["spilled_bytes"]),
        event_records=(d["event_sbet"], d["event_smrmsg"]) if "event_sbet" in d else None,
        sky=d.get("sky"),
        input_notes=tuple(d["notes"]),
    )


def write_products(result: ProcessResult, config: ProcessConfig, out_dir: str | Path) -> list[Path]:
    """Writes the CSV and JSON products of a run into ``out_dir``, all or nothing (see
    :func:`write_products_into`)."""
    with atomic_dir(out_dir) as tmp:
        write_products_into(result, config, tmp)
        names = sorted(p.name for p in tmp.iterdir())
    return [Path(out_dir) / n for n in names]


def write_products_into(result: ProcessResult, config: ProcessConfig, folder: Path) -> None:
    """Writes ``trajectory.csv`` (the final solution: smoothed when smoothing ran),
    ``forward.csv``, ``reverse.csv``, ``separation.csv`` and ``innovations_reverse.csv``
    (when the reverse pass ran), ``imu_errors.csv``, ``innovations.csv`` and
    ``rejections.csv`` (of the forward pass), ``summary.json``,
    ``config.resolved.toml``, and as configured ``trajectory_ecef.csv``,
    ``trajectory_utm.csv`` and ``trajectory.kml`` into ``folder`` (the temporary folder of
    an output; the SBET pair is written there by :func:`run`). The tables are written
    by the core's writer, which releases the interpreter, two at a time on worker threads
    while this one writes the KML."""
    out = config.output
    with ThreadPoolExecutor(max_workers=2) as pool:
        tables = [pool.submit(job) for job in _table_jobs(result, out, folder)]
        if out.kml:
            write_kml(folder / "trajectory.kml", result.trajectory)
        for t in tables:
            t.result()
    with atomic_file(folder / "summary.json") as t:
        t.write_text(json.dumps(summary(result), indent=2) + "\n", encoding="utf-8")
    with atomic_file(folder / "config.resolved.toml") as t:
        t.write_text(config.to_toml(), encoding="utf-8")


def _table_jobs(
    result: ProcessResult, out: OutputSection, folder: Path
) -> list[Callable[[], None]]:
    """The CSV products of :func:`write_products_into`, one call each."""
    traj = result.trajectory
    jobs: list[Callable[[], None]] = [
        lambda: write_trajectory_csv(folder / "trajectory.csv", traj),
        lambda: write_trajectory_csv(folder / "forward.csv", result.forward),
        lambda: _write_innovations(folder / "innovations.csv", result.innovations),
        lambda: _write_innovations(folder / "rejections.csv", result.rejections()),
        lambda: _write_imu_errors(folder / "imu_errors.csv", result),
    ]
    if "ecef" in out.frames:
        jobs.append(lambda: write_trajectory_ecef_csv(folder / "trajectory_ecef.csv", traj))
    if "utm" in out.frames:
        jobs.append(
            lambda: write_trajectory_utm_csv(folder / "trajectory_utm.csv", traj, out.utm_zone)
        )
    if result.reverse is not None:
        reverse = result.reverse
        jobs += [
            lambda: write_trajectory_csv(folder / "reverse.csv", reverse),
            lambda: _write_innovations(
                folder / "innovations_reverse.csv", result.reverse_innovations
            ),
            lambda: _write_separation(folder / "separation.csv", result),
        ]
    return jobs


def _write_separation(path: Path, result: ProcessResult) -> None:
    sep = result.separation()
    assert sep is not None
    table = np.column_stack([result.forward.time, sep])
    header = "time_s," + ",".join(COMPONENTS)
    write_csv(path, table, ["%.6f"] * table.shape[1], header)


def _write_imu_errors(path: Path, result: ProcessResult) -> None:
    e = result.imu_errors
    table = np.column_stack(
        [result.trajectory.time, e[:, 0:3] / MICRO_G, e[:, 3:6] / DEG_PER_H, e[:, 6:12] * 1e6]
    )
    header = (
        "time_s,accel_bias_x_micro_g,accel_bias_y_micro_g,accel_bias_z_micro_g,"
        "gyro_drift_x_deg_per_h,gyro_drift_y_deg_per_h,gyro_drift_z_deg_per_h,"
        "accel_scale_x_ppm,accel_scale_y_ppm,accel_scale_z_ppm,"
        "gyro_scale_x_ppm,gyro_scale_y_ppm,gyro_scale_z_ppm"
    )
    write_csv(path, table, ["%.6f"] * table.shape[1], header)


#: innovations.csv's columns (DESIGN.md: one row per satellite and observable, and per
#: component of the other measurements).
INNOVATION_HEADER = "time_s,kind,satellite,nu,sd,normalized,accepted,forced,component"


def _write_innovations(path: Path, rows: np.ndarray) -> None:
    """The innovation rows of a pass (time, kind, innovation (3), its sd (3),
    normalized, accepted, forced, ln det S, label) as CSV by the core's writer: a line
    per component that is there (its sd positive; a record without one keeps its first),
    the measurement kind by name, the satellite (``G05``; empty for none), the
    normalized innovation and the verdict of the record the component belongs to."""
    rows = np.asarray(rows, dtype=float)
    if rows.ndim != 2:
        rows = rows.reshape(-1, 15)
    present = rows[:, 5:8] > 0.0
    present[~present.any(axis=1), 0] = True
    idx, comp = np.nonzero(present)
    labels = rows[:, 12].astype(np.int64) if rows.shape[1] > 12 else np.zeros(len(rows), np.int64)
    names = [int(v) for v in np.unique(labels[labels > 0])]
    # The satellite column indexes the labels after the kinds: "" then the names.
    first = len(MEASUREMENT_KINDS)
    found = first + 1 + np.searchsorted(np.array(names, dtype=np.int64), labels)
    sat = np.where(labels > 0, found, first).astype(float)
    table = np.column_stack(
        [
            rows[idx, 0],
            rows[idx, 1],
            sat[idx],
            rows[idx, 2 + comp],
            rows[idx, 5 + comp],
            rows[idx, 8],
            rows[idx, 9],
            rows[idx, 10],
            comp + 1.0,
        ]
    )
    text = [*MEASUREMENT_KINDS, "", *(satellite_name(v) for v in names)]
    formats = ["%.6f", "%s", "%s", "%.6g", "%.6g", "%.4f", "%.0f", "%.0f", "%.0f"]
    write_csv(path, table.reshape(-1, 9), formats, INNOVATION_HEADER, text)


def measurement_counts(inn: np.ndarray) -> dict[str, dict[str, int]]:
    """Used and rejected updates per measurement kind of a pass's innovation rows."""
    return {
        k: {
            "used": int(np.sum((inn[:, 1] == i) & (inn[:, 9] > 0.5))),
            "rejected": int(np.sum((inn[:, 1] == i) & (inn[:, 9] < 0.5))),
        }
        for i, k in enumerate(MEASUREMENT_KINDS)
    }


def satellite_counts(inn: np.ndarray) -> dict[str, dict[str, Any]]:
    """Per constellation (RINEX letter) of a pass's tightly coupled rows: the satellites
    seen, and each kind's used and rejected measurements (a carrier phase difference
    across a cycle slip counts as rejected); empty without any."""
    kinds = {MEASUREMENT_KINDS.index(k): k for k in RANGE_KINDS if k in MEASUREMENT_KINDS}
    rows = inn[np.isin(inn[:, 1], list(kinds))] if kinds else inn[:0]
    out: dict[str, dict[str, Any]] = {}
    labels = rows[:, 12].astype(np.int64)
    for letter in sorted({chr(int(v) // 256) for v in labels}):
        mine = labels // 256 == ord(letter)
        entry: dict[str, Any] = {"satellites": int(np.unique(labels[mine] % 256).size)}
        for i, k in kinds.items():
            of = mine & (rows[:, 1] == i)
            entry[k] = {
                "used": int(np.sum(of & (rows[:, 9] > 0.5))),
                "rejected": int(np.sum(of & (rows[:, 9] < 0.5))),
            }
        out[letter] = entry
    return out


def summary(result: ProcessResult) -> dict[str, Any]:
    """Counts, alignment and timing of a run, in user units."""
    inn = result.innovations
    a = result.alignment
    out: dict[str, Any] = {
        "epochs": len(result.trajectory),
        "solution": "smoothed" if result.smoothed else "forward",
        "smoothing_note": result.smoothing_note,
        "states": result.state_names,
        "filter_seconds": result.seconds,
        "smoother_spilled_bytes": result.spilled_bytes,
        "output_decimation": result.decimation,
        "input_notes": list(result.input_notes),
        "gnss_epochs_outside_imu": result.gnss_outside,
        "static_intervals_s": result.static_intervals.tolist(),
        "measurements": measurement_counts(inn),
        "forced_after_rejections": int(np.sum(inn[:, 10] > 0.5)),
        "rejections": [
            {
                "time_s": float(r[0]),
                "kind": MEASUREMENT_KINDS[int(r[1])],
                "size": float(np.linalg.norm(r[2:5])),
                "normalized": float(r[8]),
                "reason": "normalized innovation above the gate",
            }
            for r in result.rejections()
            if MEASUREMENT_KINDS[int(r[1])] in ("gnss_position", "gnss_velocity")
        ],
    }
    if result.gps_week is not None:
        out["gps_week"] = result.gps_week
    if result.config_dir is not None:
        out["config_dir"] = result.config_dir
    if result.sensor_products:
        out["sensor_products"] = list(result.sensor_products)
    if result.gnss_raw is not None:
        out["gnss_raw"] = {k: v for k, v in result.gnss_raw.items() if k != "options"}
    sats = satellite_counts(inn)
    if sats:
        out["satellites"] = sats
    if result.reverse is not None:
        out["reverse_measurements"] = measurement_counts(result.reverse_innovations)
    if result.withheld:
        out["withheld_gnss"] = result.withheld
    if result.verdict is not None:
        out["quality"] = result.verdict.to_json()
    lever = result.lever_arm_estimate()
    if lever is not None:
        out["lever_arm"] = {
            "configured_m": list(result.lever_arm_b),
            "estimated_m": lever[0].round(4).tolist(),
            "sd_m": lever[1].round(4).tolist(),
        }
    sep = result.separation()
    if sep is not None:
        out["separation"] = separation_stats(sep)
        ra = result.reverse_alignment
        if ra is not None:
            out["reverse_alignment"] = {"method": ra.method}
            if ra.motion_window is not None:
                out["reverse_alignment"].update(motion_summary(ra, result.reverse))
            if ra.aligned_euler is not None and ra.aligned_sd is not None:
                out["reverse_alignment"] |= {
                    "aligned_time_s": ra.aligned_time,
                    "aligned_deg": (ra.aligned_euler / DEG).tolist(),
                    "aligned_sd_mgon": (ra.aligned_sd / MGON).tolist(),
                }
    out["alignment"] = {"method": a.method}
    if a.motion_window is not None and a.motion_euler is not None and a.motion_sd is not None:
        out["alignment"].update(motion_summary(a, result.forward))
    if a.coarse_euler is not None:
        out["alignment"] |= {
            "interval_s": list(a.interval or ()),
            "coarse_deg": (a.coarse_euler / DEG).tolist(),
            "coarse_sd_mgon": (a.coarse_sd / MGON).tolist(),
        }
    if a.aligned_euler is not None:
        out.setdefault("alignment", {}).update(
            {
                "aligned_time_s": a.aligned_time,
                "aligned_deg": (a.aligned_euler / DEG).tolist(),
                "aligned_sd_mgon": (a.aligned_sd / MGON).tolist(),
            }
        )
    return out


def own_window_notes(cfg: ProcessConfig, result: ProcessResult) -> list[str]:
    """A line per pass that aligned in the track's own best window (none as fast, long
    and straight as ``[alignment]`` asks: the core's motion module docs), or that aligned
    static in ``mode = "auto"`` although gyrocompassing gives a heading sigma above
    ``max_gyrocompass_sd_deg`` (the track gave no better heading)."""
    a = cfg.alignment
    out = []
    for name, al in (("forward", result.alignment), ("reverse", result.reverse_alignment)):
        if (
            al is not None
            and a.mode == "auto"
            and al.method == "static"
            and al.coarse_sd is not None
            and al.coarse_sd[2] > math.radians(a.max_gyrocompass_sd_deg)
        ):
            out.append(
                f"{name} pass aligned static (gyrocompassing: heading sd "
                f"{math.degrees(al.coarse_sd[2]):.1f} deg, above max_gyrocompass_sd_deg = "
                f"{a.max_gyrocompass_sd_deg:g}): the GNSS track gives no better heading (it "
                "does not move beyond its noise)"
            )
        if al is None or al.motion_window is None or al.motion_speed_mps is None:
            continue
        length = al.motion_window[1] - al.motion_window[0]
        if al.motion_own:
            out.append(
                f"{name} pass aligned in motion in the track's own best window: "
                f"{length:.1f} s at {al.motion_speed_mps:.2f} m/s from "
                f"{al.motion_window[0]:.2f} s (none at motion_min_speed_mps = "
                f"{a.motion_min_speed_mps:g} for motion_window_s = {a.motion_window_s:g})"
            )
    return out


#: The heading of an in-motion alignment has converged once its sigma is within this
#: factor of the median sigma of the pass while moving.
CONVERGED_FACTOR = 2.0


def motion_summary(a: Alignment, traj: Trajectory | None = None) -> dict[str, Any]:
    """The motion window of an in-motion alignment, in user units; with the pass's
    trajectory also the convergence: the time after the vehicle starts to move (in the
    direction of the pass) at which the heading sigma first comes within
    :data:`CONVERGED_FACTOR` of its median while moving, the sigma then, and the sigma
    60 s after the start of the motion."""
    assert a.motion_window is not None and a.motion_euler is not None and a.motion_sd is not None
    out: dict[str, Any] = {
        "motion_window_s": list(a.motion_window),
        "motion_speed_mps": a.motion_speed_mps,
        "motion_deg": (a.motion_euler / DEG).tolist(),
        "motion_sd_deg": (a.motion_sd / DEG).tolist(),
    }
    if traj is None or traj.sd is None:
        return out
    t_mid = 0.5 * (a.motion_window[0] + a.motion_window[1])
    t, sd = traj.time, traj.sd[:, 8]
    reverse = t_mid > 0.5 * (t[0] + t[-1])
    moving = np.linalg.norm(traj.state[:, 4:7], axis=1) > 0.5
    if not np.any(moving):
        return out
    k0 = int(moving.size - 1 - np.argmax(moving[::-1])) if reverse else int(np.argmax(moving))
    t_move = float(t[k0])
    limit = CONVERGED_FACTOR * float(np.median(sd[moving]))
    ahead = t <= t_move if reverse else t >= t_move
    idx = np.flatnonzero(ahead & moving & (sd <= limit))
    out["motion_start_s"] = t_move
    if idx.size:
        k = int(idx[-1] if reverse else idx[0])
        out["converged_after_s"] = float(abs(t[k] - t_move))
        out["converged_heading_sd_deg"] = float(sd[k] / DEG)
    k60 = int(np.clip(np.searchsorted(t, t_move + (-60.0 if reverse else 60.0)), 0, t.size - 1))
    out["heading_sd_60s_deg"] = float(sd[k60] / DEG)
    return out


def separation_stats(sep: np.ndarray) -> dict[str, dict[str, float]]:
    """RMS, mean, max |.| and 95th percentile of |.| of each separation component, and of
    the horizontal separation."""
    cols = {name: sep[:, i] for i, name in enumerate(COMPONENTS)}
    cols["horizontal_m"] = np.hypot(sep[:, 0], sep[:, 1])
    return {
        name: {
            "rms": float(np.sqrt(np.mean(v**2))),
            "mean": float(np.mean(v)),
            "max": float(np.max(np.abs(v))),
            "p95": float(np.percentile(np.abs(v), 95)),
        }
        for name, v in cols.items()
    }


#: IMU samples more than this before the first / after the last GNSS epoch are not
#: processed (s).
GNSS_SPAN_MARGIN_S = 1.0


def within_gnss(imu: np.ndarray, g: GnssPositions, notes: list[str]) -> np.ndarray:
    """The IMU record cut to the GNSS span (with :data:`GNSS_SPAN_MARGIN_S`): before the
    first fix the position is unknown and, without GNSS, no rest can be confirmed, so those
    samples would be free-inertial guesswork (the UAV recording: 22 s before its first fix).
    The cut is listed in ``notes``."""
    if imu.shape[0] < 2 or len(g.time_s) == 0:
        return imu
    a, b = float(g.time_s[0]) - GNSS_SPAN_MARGIN_S, float(g.time_s[-1]) + GNSS_SPAN_MARGIN_S
    # The IMU times increase (every reader checks): the span is a slice, a view.
    t = imu[:, 0]
    i, j = int(np.searchsorted(t, a, side="left")), int(np.searchsorted(t, b, side="right"))
    if (i == 0 and j == t.size) or j - i < 2:
        return imu
    before, after = float(a - imu[0, 0]), float(imu[-1, 0] - b)
    parts = [
        f"{x:.1f} s {w}"
        for x, w in ((before, "before the first"), (after, "after the last"))
        if x > 0
    ]
    notes.append(f"IMU samples {' and '.join(parts)} GNSS epoch not processed")
    return imu[i:j]


def _accepted_gnss_times(result: ProcessResult) -> np.ndarray:
    inn = result.innovations
    return inn[(inn[:, 1] == kind_code("gnss_position")) & (inn[:, 9] > 0.5), 0]


def withhold_windows(cfg: ProcessConfig, g: GnssPositions) -> list[tuple[float, float]]:
    """The GNSS windows to withhold (GPS s), from ``[input] withhold_gnss_*``."""
    assert cfg.input is not None
    i = cfg.input
    if not len(g):
        if i.withhold_gnss_windows_s or i.withhold_gnss_every_s > 0:
            raise InputError("[input] withhold_gnss_*: there is no GNSS solution to withhold")
        return []
    t0, t1 = float(g.time_s[0]), float(g.time_s[-1])
    out = [(t0 + a, t0 + b) for a, b in i.withhold_gnss_windows_s]
    if i.withhold_gnss_every_s > 0:
        count = (t1 - t0 - i.withhold_gnss_offset_s) / i.withhold_gnss_every_s
        if count > MAX_WITHHOLD_WINDOWS:
            raise InputError(
                f"[input] withhold_gnss_every_s = {i.withhold_gnss_every_s:g}: {count:.0f} "
                f"windows over the {t1 - t0:.0f} s of GNSS, at most {MAX_WITHHOLD_WINDOWS}"
            )
        out += withhold.repeating_windows(
            t0, t1, i.withhold_gnss_every_s, i.withhold_gnss_duration_s, i.withhold_gnss_offset_s
        )
    return sorted(out)


def process_file(
    config_path: str | Path,
    out_dir: str | Path | None = None,
    progress: Callable[[str, int, int], object] | None = None,
    reference: str | Path | None = None,
) -> tuple[ProcessResult, list[Path]]:
    """Reads the config and its inputs, runs, writes the output folder (see
    :func:`_process_file`); a ``[gnss_raw]`` table's RTKLIB run works in a temporary
    folder."""
    with tempfile.TemporaryDirectory(prefix="gnssins-gnss-") as work:
        return _process_file(config_path, out_dir, progress, reference, Path(work))


def _raw_gnss(
    cfg: ProcessConfig, base: Path, out: Path, work: Path, notes: list[str]
) -> tuple[ProcessConfig, tuple[gnss_raw.RawGnss, gnss_raw.GnssSummary, Path] | None]:
    """With ``[gnss_raw]``: the GNSS solution from RTKLIB (or the output folder's cached
    one), and the config reading it."""
    if cfg.gnss_raw is None or cfg.input is None:
        return cfg, None
    settings = gnss_raw.from_section(cfg.gnss_raw, base)
    pos, summary, reused = gnss_raw.cached_or_run(settings, out, work)
    notes.append(
        f"GNSS from RTKLIB {summary.version} ({summary.mode}): {summary.epochs} epochs, "
        f"fix {100 * summary.shares['fix']:.1f} %" + ("; cached gnss.pos reused" if reused else "")
    )
    notes += summary.notes
    return gnss_raw.reading(cfg, pos), (settings, summary, pos)


def _process_file(
    config_path: str | Path,
    out_dir: str | Path | None,
    progress: Callable[[str, int, int], object] | None,
    reference: str | Path | None,
    work: Path,
) -> tuple[ProcessResult, list[Path]]:
    """Reads the config and its inputs, runs, writes the output folder. ``progress`` as
    for :func:`run`, and also called as ``progress("reading" / "writing", 0, 1)`` and
    ``(..., 1, 1)`` around those steps. ``reference`` (a trajectory CSV, SBET or KF-GINS
    .nav; default ``[input] reference``) is compared with the final solution."""
    tell = progress or (lambda stage, done, total: None)
    path = Path(config_path)
    cfg = load_config(path)
    if cfg.input is None:
        raise FileFormatError(path, "[input]: missing (imu and gnss files)")
    base = path.resolve().parent
    if reference is None and cfg.input.reference:
        reference = base / cfg.input.reference
    notes: list[str] = []
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    tell("reading", 0, 1)
    left = cfg.estimates()
    if left:
        raise FileFormatError(path, ESTIMATE_LEFT.format(left[0]))
    out = Path(out_dir) if out_dir is not None else base / cfg.output.dir
    # The config as the user wrote it goes into config.resolved.toml; the one that reads
    # the RTKLIB solution (a temporary file) into the run.
    cfg_file = cfg
    cfg, raw = _raw_gnss(cfg, base, out, work, notes)
    ranges = None
    if cfg.gnss_raw is not None and cfg.gnss_raw.coupling == "tight":
        ranges = gnss_raw.tight_ranges(cfg.gnss_raw, base, work)
        notes.append(
            "tight coupling: each satellite's pseudorange and range rate in the filter; "
            "RTKLIB's positions align and start the passes"
        )
    rec = read_recording(cfg, path, notes)
    mount = cfg.imu_mounting
    imu = vehicle_imu(rec.imu, mount.rpy(), mount.misalignment_deg, mount.offset(), copy=False)
    gnss, vel, heading = rec.gnss, rec.gnss_velocity, rec.heading
    if rec.gnss_path is None:
        ends = "start and end" if cfg.alignment.end_lat_lon_deg_height_m else "start"
        notes.append(f"no GNSS positions: the passes start from the known {ends} point")
    imu = within_gnss(imu, gnss, notes)
    windows = withhold_windows(cfg, gnss)
    if windows and ranges is not None:
        # The ranges would still aid the filter in the windows: the scores would be false.
        raise FileFormatError(
            path,
            '[input] withhold_gnss_*: not with [gnss_raw] coupling = "tight" yet (the '
            "satellites' ranges are not withheld)",
        )
    withheld = None
    if windows:
        gnss, withheld = withhold.split(gnss, windows)
        # The receiver's velocity and heading are lost with its positions.
        vel, heading = withhold.outside(vel, windows), withhold.outside(heading, windows)
    ref = read_any_trajectory(reference) if reference is not None else None
    ref_name = Path(reference).name if reference is not None else ""
    timings["reading the inputs"] = time.perf_counter() - t0
    with atomic_dir(out) as tmp:
        if raw is not None:
            settings, raw_summary, pos = raw
            shutil.copyfile(pos, tmp / gnss_raw.CACHE_POS)
            raw_summary.pos = out / gnss_raw.CACHE_POS
            gnss_raw.write_record(tmp, settings, raw_summary)
        binary: dict[str, Any] = {}
        events = sensor_export.process_events(cfg, base, gnss.week, notes)
        if cfg.output.sbet:
            binary = {
                "sbet": tmp / "trajectory.sbet",
                "smrmsg": tmp / "trajectory.smrmsg",
                # Each scanner's pair from the same records, while the passes run, and the
                # records the events need.
                "scanners": sensor_export.scanner_files(cfg, tmp),
                "events": None if events is None else events.time_s,
            }
        tell("reading", 1, 1)
        result = run(
            cfg,
            imu,
            gnss,
            vel,
            gnss_source=str(rec.gnss_path or "gnss"),
            progress=progress,
            heading=heading,
            baro=rec.baro,
            ranges=ranges,
            **binary,
        )
        notes.extend(result.input_notes)
        scores = None
        if withheld is not None:
            lever = cfg.lever_arm.antenna()
            scores = withhold.summary(
                {
                    "forward": withhold.score(result.forward, withheld, windows, lever),
                    "final": withhold.score(result.trajectory, withheld, windows, lever),
                }
            )
        verdict = judge(result)
        clock_check(verdict, imu, gnss, vel)
        notes.extend(own_window_notes(cfg, result))
        timings["filter (forward, reverse, smoothing)"] = result.seconds
        tell("writing", 0, 1)
        t0 = time.perf_counter()
        tables = sensor_export.process_products(
            cfg,
            base,
            tmp,
            gnss.week,
            events,
            result.event_records,
            float(np.median(np.diff(imu[:, 0]))),
            _accepted_gnss_times(result),
            notes,
        )
        result = dataclasses.replace(
            result,
            input_notes=tuple(notes),
            withheld=scores,
            verdict=verdict,
            gps_week=gnss.week,
            config_dir=str(base),
            gnss_raw=None if raw is None else raw[1].to_json(),
            sensor_products=tuple(sensor_export.describe(t) for t in tables),
        )
        write_products_into(result, cfg_file, tmp)
        comparison, comparison_stats = None, None
        if ref is not None:
            try:
                comparison = compare(result.trajectory, ref)
            except ValueError as e:
                raise InputError(f"{reference}: {e}") from None
            with atomic_file(tmp / "comparison.json") as t:
                comparison_stats = comparison.report()
                t.write_text(json.dumps(comparison_stats, indent=2) + "\n", encoding="utf-8")
        timings["writing the products"] = time.perf_counter() - t0
        if cfg.output.report:
            t0 = time.perf_counter()
            figures = report.process_figures(
                result, cfg.filter.innovation_gate, comparison, ref_name
            )
            timings["report plots"] = time.perf_counter() - t0
            page = report.Report(
                title=f"gnssins: {path.name}",
                subtitle=f"IMU {rec.imu_path.name}, "
                + (f"GNSS {rec.gnss_path.name}" if rec.gnss_path else "no GNSS positions")
                + (f", reference {ref_name}" if ref_name else ""),
                tables=[report.summary_table(summary(result))],
                figures=figures,
                texts={"Resolved configuration": cfg_file.to_toml()},
            )
            if comparison_stats is not None:
                page.tables.append(report.comparison_table(comparison_stats, ref_name))
            if result.withheld:
                page.tables.append(report.withheld_table(result.withheld))
            if raw is not None:
                page.tables.append(report.gnss_raw_table(raw[1]))
                figures.append(report.gnss_raw_figure(tmp / gnss_raw.CACHE_POS))
            sat_table = report.satellite_table(result.innovations)
            if sat_table is not None:
                page.tables.append(sat_table)
            sat_figure = report.satellite_figure(result.innovations)
            if sat_figure is not None:
                figures.append(sat_figure)
            if result.sky is not None and len(result.sky):
                figures.append(report.sky_figure(result.sky, result.innovations))
            if tables:
                page.tables.append(report.sensor_summary_table(tables))
                figures += [report.sensor_figure(result, t) for t in tables]
            page.tables.append(report.timing_table(timings))
            report.write_report(tmp, page)
        tell("writing", 1, 1)
        names = sorted(p.name for p in tmp.iterdir())
    return result, [out / n for n in names]
