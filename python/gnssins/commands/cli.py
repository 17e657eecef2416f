"""The ``gnssins`` command line (click).

Exit status: 0 success, 1 bad input (a one-line message naming the file, line or field;
also for usage errors), 2 internal error, 3 (``process``) products written but the
verdict on them is "failed" (:mod:`gnssins.run.quality`). Every command's ``--help`` has examples.
"""

from __future__ import annotations

import contextlib
import gc
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NoReturn

import click

from gnssins.errors import EXIT_FAILED, FailedVerdictError, GnssinsError, InternalError
from gnssins.io import IMU_FORMATS

EXIT_OK = 0
EXIT_BAD_INPUT = 1
EXIT_INTERNAL = 2
#: process: the products are written, but the verdict on them is "failed".
EXIT_FAILED_VERDICT = EXIT_FAILED

_CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
_POSITIVE = click.FloatRange(min=0.0, min_open=True)
#: ``imu-noise --format``: the IMU formats of the input registry read from a file of
#: their own (:data:`gnssins.run.inputs.STANDALONE_IMU_FORMATS`).
IMU_NOISE_FORMATS = ("auto", "npz", "kfgins", "text")
#: ``simulate --vehicle``: :data:`gnssins.sim.VEHICLES`, spelled out here for a --help
#: without NumPy (tests/test_sim.py checks they agree).
SIM_VEHICLES = ("helicopter", "fixed-wing", "car", "pedestrian", "multicopter")
#: ``tune --objective``: :data:`gnssins.tuning.tune.OBJECTIVES`, likewise
#: (tests/test_tune.py checks they agree).
TUNE_OBJECTIVES = ("bridging", "likelihood")


def _examples(*lines: str) -> str:
    """An epilog of examples, kept as written (click's \\b: no rewrapping)."""
    return "\b\nExamples:\n" + "\n".join(f"  {x}" for x in lines)


#: simulate's flags that set one SimConfig field each: flag -> (field, type, help).
_SIM_FLAGS: dict[str, tuple[str, type, str]] = {
    "--duration": ("duration_s", float, "flight length incl. rest, s (default 7200)"),
    "--rest": ("rest_s", float, "rest on the ground at each end, s (default 600)"),
    "--imu-rate": ("imu_rate_hz", float, "IMU rate, Hz (default 1000)"),
    "--gnss-rate": ("gnss_rate_hz", float, "GNSS rate, Hz (default 5)"),
    "--seed": ("seed", int, "seed of all random draws (default 1)"),
    "--lat": ("lat_deg", float, "take-off latitude, deg (default 48.2)"),
    "--lon": ("lon_deg", float, "take-off longitude, deg (default 16.37)"),
    "--height": ("height_m", float, "take-off ellipsoidal height, m (default 180)"),
    "--gps-week": ("gps_week", int, "GPS week of the start (default 2400)"),
    "--start-tow": ("start_tow_s", float, "GPS seconds of week at the start (default 345600)"),
    "--speed": ("speed_mps", float, "survey speed, m/s (default 50)"),
    "--bank": ("bank_deg", float, "bank in the turns, deg (default 25)"),
    "--line-duration": ("line_s", float, "nominal survey line duration, s (default 300)"),
    "--heading": (
        "initial_heading_deg",
        float,
        "heading on the ground and of the first line, deg (default 20)",
    ),
    "--gnss-sigma-h": ("gnss_sigma_horizontal_m", float, "GNSS noise per horizontal axis, m"),
    "--gnss-sigma-v": ("gnss_sigma_vertical_m", float, "GNSS vertical noise, m"),
    "--outlier-fraction": ("outlier_fraction", float, "fraction of GNSS outliers 0..1"),
    "--window-start": ("window_start_s", float, "simulate from this time, s from the start"),
    "--window-end": ("window_end_s", float, "simulate up to this time, s from the start"),
    "--events": ("events_hz", float, "camera events (exposures) at this rate while airborne, Hz"),
    "--baro": ("baro_rate_hz", float, "a barometer at this rate, Hz (writes baro.txt)"),
}


@click.group(context_settings=_CONTEXT)
def cli() -> None:
    """Open GNSS/IMU integration for precise trajectories."""


@cli.command(
    short_help="the paper's experiment: simulate, filter with 9 and 15 states, compare",
    epilog=_examples("gnssins demo", "gnssins demo --out demo-out --duration 1800 --imu-rate 200"),
)
@click.option("--out", default="demo-out", show_default=True, help="output folder")
@click.option(
    "--duration", type=_POSITIVE, default=7200.0, show_default=True, help="flight length, s"
)
@click.option("--imu-rate", type=_POSITIVE, default=1000.0, show_default=True, help="IMU rate, Hz")
@click.option("--seed", type=int, default=1, show_default=True, help="seed of the random draws")
@click.option("--quiet", "-q", is_flag=True, help="print nothing but errors")
def demo(out: str, duration: float, imu_rate: float, seed: int, quiet: bool) -> None:
    """The paper's experiment: simulate the 2 h helicopter survey flight, process it with
    the 9-state and the 15-state filter, print their deviations from the exact truth."""
    from gnssins.commands.demo import run_demo

    report = run_demo(out_dir=out, duration_s=duration, imu_rate_hz=imu_rate, seed=seed)
    if not quiet:
        click.echo(report)
        click.echo(f"\nfiles written to {out}/")


def _raw_gnss_options(cfg: Any, navs: tuple[str, ...], mask: str | None, timed: bool) -> None:
    """simulate's --raw-gnss and --sky-mask into ``cfg``: the navigation files, the flight
    10 min after the first file's first record (unless a --config gave the time), the
    blockages of the mask file (refused naming its line)."""
    import datetime as dt
    from pathlib import Path

    from gnssins.errors import FileFormatError, InputError
    from gnssins.gnss.raw import nav_first_epoch
    from gnssins.io.gnss import GPS_EPOCH

    for p in navs:
        if not Path(p).is_file():
            raise InputError(f"--raw-gnss: {p}: no such navigation file")
    cfg.raw_nav = [str(Path(p).resolve()) for p in navs]
    if not timed:
        d = nav_first_epoch(Path(navs[0])) + dt.timedelta(minutes=10) - GPS_EPOCH
        cfg.gps_week, cfg.start_tow_s = d.days // 7, float((d.days % 7) * 86400 + d.seconds)
    if mask:
        path = Path(mask)
        if not path.is_file():
            raise InputError(f"--sky-mask: {mask}: no such file")
        blocks = []
        for k, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            text = line.split("#")[0].strip()
            if not text:
                continue
            try:
                v = [float(x) for x in text.split()]
            except ValueError:
                raise FileFormatError(path, f"not numbers: {text!r}", k) from None
            if len(v) not in (3, 5):
                raise FileFormatError(
                    path, "az_from_deg az_to_deg min_elevation_deg [t_from_s t_to_s]", k
                )
            t0, t1 = (v[3], v[4]) if len(v) == 5 else (0.0, cfg.duration_s)
            blocks.append((t0, t1, v[0], v[1], v[2]))
        cfg.raw_blockages = blocks


def _sim_options(f: Callable[..., None]) -> Callable[..., None]:
    for flag, (name, typ, text) in reversed(list(_SIM_FLAGS.items())):
        f = click.option(flag, name, type=typ, default=None, help=text)(f)
    return f


@cli.command(
    "simulate",
    short_help="simulate a flight, a drive or a walk with exact truth",
    epilog=_examples(
        "gnssins simulate --out sim --duration 900 --rest 60 --imu-rate 200",
        "gnssins simulate --out sim2 --outage 300 360 --outlier-fraction 0.01 --imu-format npz",
        "gnssins simulate --out drone --imu-profile mems --heading 250 --duration 1800 --rest 120",
        "gnssins simulate --out walk --vehicle pedestrian",
        "gnssins simulate --out raw --raw-gnss brdc.rnx --sky-mask slope.txt",
    ),
)
@click.option("--out", required=True, help="output folder")
@click.option("--config", "config_file", help="JSON file of parameters (e.g. a simulation.json)")
@click.option(
    "--vehicle",
    type=click.Choice(SIM_VEHICLES),
    default=None,
    help="what moves, with its own defaults (pattern, IMU grade and rate, GNSS); "
    "default: the helicopter, or the --config file's",
)
@_sim_options
@click.option(
    "--lever-arm",
    nargs=3,
    type=float,
    default=None,
    metavar="X Y Z",
    help="IMU to antenna in the body frame (forward, right, down), m",
)
@click.option(
    "--outage",
    nargs=2,
    type=float,
    multiple=True,
    metavar="START END",
    help="GNSS outage window, s from the start (repeatable)",
)
@click.option("--error-free", is_flag=True, help="no IMU sensor errors")
@click.option(
    "--imu-profile",
    type=click.Choice(["navigation", "tactical", "mems"]),
    default=None,
    help="sensor errors of an IMU grade (as gnssins init --profile; default: the paper's)",
)
@click.option(
    "--static",
    "static_s",
    type=_POSITIVE,
    default=None,
    help="only a rest of this many seconds (a static record for gnssins imu-noise)",
)
@click.option(
    "--raw-gnss",
    "raw_gnss",
    multiple=True,
    metavar="NAV.rnx",
    help="also the antenna's raw observations (rover.obs, RINEX 3) against the orbits of "
    "this navigation file (repeatable), at its hours unless --config says when",
)
@click.option(
    "--base-offset",
    nargs=3,
    type=float,
    default=None,
    metavar="E N U",
    help="with --raw-gnss: a base station's observations too (base.obs), this far east, "
    "north, up of the first antenna position, m",
)
@click.option(
    "--raw-systems",
    metavar="LETTERS",
    default=None,
    help="with --raw-gnss: the constellations simulated by RINEX letter, G R E C "
    "(default G); each needs its ephemerides in the navigation files",
)
@click.option(
    "--sky-mask",
    help="with --raw-gnss: blockages, a line each: az_from_deg az_to_deg "
    "min_elevation_deg [t_from_s t_to_s]",
)
@click.option("--quiet", "-q", is_flag=True, help="print nothing but errors")
@click.option(
    "--imu-format",
    type=click.Choice(IMU_FORMATS),
    default="both",
    show_default=True,
    help="IMU file format(s)",
)
@click.option(
    "--truth-rate",
    type=_POSITIVE,
    default=100.0,
    show_default=True,
    help="rate of truth.csv, Hz (truth.npz has every IMU epoch)",
)
def simulate_cmd(
    out: str,
    config_file: str | None,
    vehicle: str | None,
    lever_arm: tuple[float, float, float] | None,
    outage: tuple[tuple[float, float], ...],
    error_free: bool,
    imu_profile: str | None,
    imu_format: str,
    truth_rate: float,
    quiet: bool,
    static_s: float | None,
    raw_gnss: tuple[str, ...],
    raw_systems: str | None,
    sky_mask: str | None,
    base_offset: tuple[float, float, float] | None,
    **fields: Any,
) -> None:
    """Simulate a helicopter survey flight (or, with --vehicle, a fixed-wing aircraft, a
    car, a hand-held walk or a multicopter): exact truth, IMU increments with sensor
    errors, GNSS positions; writes IMU, GNSS, truth and parameter files (and a
    process.toml)."""
    from gnssins.sim import SimConfig, load_sim_config, profile_errors, simulate, write_simulation

    if vehicle and config_file:
        raise click.UsageError("--vehicle and --config: give one (the file names its vehicle)")
    cfg = load_sim_config(config_file) if config_file else SimConfig()
    if vehicle:
        cfg = SimConfig.for_vehicle(vehicle)
    if imu_profile:
        for name, v in profile_errors(imu_profile).items():
            setattr(cfg, name, v)
    for name, v in fields.items():
        if v is not None:
            setattr(cfg, name, v)
    if lever_arm:
        cfg.lever_arm_m = tuple(lever_arm)
    if outage:
        cfg.outages_s = [(a, b) for a, b in outage]
    if error_free:
        cfg.sensor_errors = False
    if raw_gnss:
        _raw_gnss_options(cfg, raw_gnss, sky_mask, timed=config_file is not None)
        if base_offset:
            cfg.raw_base_offset_m = tuple(base_offset)
        if raw_systems is not None:
            letters = raw_systems.upper()
            bad = [c for c in letters if c not in "GREC"]
            if bad or not letters:
                what = f"{bad[0]} is not G, R, E or C" if bad else "no constellation"
                raise click.UsageError(f"--raw-systems {raw_systems!r}: {what}")
            cfg.raw_systems = letters
    elif sky_mask or base_offset or raw_systems:
        raise click.UsageError("--sky-mask, --base-offset and --raw-systems go with --raw-gnss")
    if static_s is not None:
        # A rest that long, then a short flight that is not simulated.
        cfg.rest_s, cfg.duration_s, cfg.window_start_s = static_s, 2 * static_s + 600.0, 0.0
        cfg.window_end_s = static_s
    result = simulate(cfg)
    files = write_simulation(result, out, imu_format=imu_format, truth_rate_hz=truth_rate)
    if quiet:
        return
    click.echo(
        f"simulated {cfg.duration_s:.0f} s: {result.imu.shape[0]} IMU samples, "
        f"{len(result.gnss)} GNSS epochs ({int(result.gnss_outlier.sum())} outliers)"
    )
    for f in files:
        click.echo(f"  {f}")


@cli.command(
    short_help="write a commented processing configuration",
    epilog=_examples(
        "gnssins init flight.toml --imu imu.txt --gnss rover.pos",
        "gnssins init drone.toml --imu imu.csv --gnss rover.pos --profile mems",
        "gnssins init heli.toml --imu imu.npz --rover rover.obs --base base.obs",
    ),
)
@click.argument("config")
@click.option("--imu", help="IMU file (default imu.txt)")
@click.option("--gnss", help="GNSS solution (default gnss.pos)")
@click.option("--rover", help="raw GNSS observations instead: a [gnss_raw] table (RTKLIB)")
@click.option("--base", "base_station", help="with --rover: the base station's observations")
@click.option(
    "--profile",
    type=click.Choice(("navigation", "tactical", "mems")),
    default="navigation",
    show_default=True,
    help="IMU grade of the error model (navigation: the paper's values)",
)
@click.option(
    "--lever-arm",
    nargs=3,
    type=float,
    default=(0.0, 0.0, 0.0),
    metavar="X Y Z",
    help="IMU centre to antenna phase centre, body forward, right, down (m)",
)
@click.option("--force", is_flag=True, help="overwrite an existing file")
@click.option("--quiet", "-q", is_flag=True, help="print nothing but errors")
def init(
    config: str,
    imu: str | None,
    gnss: str | None,
    rover: str | None,
    base_station: str | None,
    profile: str,
    lever_arm: tuple[float, float, float],
    force: bool,
    quiet: bool,
) -> None:
    """Write a commented processing configuration CONFIG with the defaults of an IMU
    grade, pointing at the input files (or at raw GNSS observations with --rover)."""
    from gnssins.commands.init import write_template

    p = write_template(config, profile, imu, gnss, force, lever_arm, rover, base_station)
    if not quiet:
        click.echo(f"wrote {p} ({profile}-grade IMU); edit it, then: gnssins process {p}")


@cli.command(
    short_help="run the Kalman filter on an IMU record and a GNSS solution",
    epilog=_examples(
        "gnssins process flight.toml",
        "gnssins process sim/process.toml --out sim/result --quiet",
        "gnssins process flight.toml --reference vendor.sbet",
    ),
)
@click.argument("config")
@click.option("--out", help="output folder (default: [output] dir of the config)")
@click.option(
    "--reference",
    help="reference trajectory (CSV, SBET, .nav or a UMN .mat) for comparison.json and the report "
    "(default: [input] reference)",
)
@click.option("--quiet", "-q", is_flag=True, help="no progress bars and no summary (errors only)")
def process(config: str, out: str | None, reference: str | None, quiet: bool) -> None:
    """Run the GNSS/IMU Kalman filter as configured in CONFIG (TOML, see
    docs/configuration.md) and write the trajectory and its diagnostics."""
    from gnssins.run.process import process_file, summary

    if quiet:  # nothing to show: rich is not even imported
        result, files = process_file(config, out, reference=reference)
    else:
        from rich.console import Console

        err = Console(stderr=True)
        if err.is_terminal:
            with _progress_bars(err) as tell:
                result, files = process_file(config, out, tell, reference)
        else:
            result, files = process_file(config, out, reference=reference)
        Console(soft_wrap=True).print(_summary_table(summary(result), result, files))
    v = result.verdict
    if v is not None and v.level == "failed":
        raise FailedVerdictError(f"verdict failed (products written): {v.line()}")
    if v is not None and v.level == "doubtful" and not quiet:
        err.print(f"gnssins process: verdict doubtful: {v.line()}")


@cli.command(
    "export",
    short_help="sensor products (camera EO, scanner SBET) from a finished output folder",
    epilog=_examples(
        "gnssins export out --sensor cam --events events.txt --crs EPSG:25833 --out cam.csv",
        "gnssins export out --sensor cam --format metashape --heights orthometric --out eo.csv",
        "gnssins export out --sensor lidar --format sbet --out lidar.sbet",
    ),
)
@click.argument("output_dir")
@click.option("--sensor", "sensor", required=True, help="name of a [[sensor]] of the config")
@click.option(
    "--config",
    "config_file",
    help="config with [[sensor]] and [export] (default: OUTPUT_DIR/config.resolved.toml)",
)
@click.option("--events", help="event file (default: [input] events of the config)")
@click.option("--crs", help='map CRS: EPSG:XXXX or a PROJ string (default: [export] crs, "utm")')
@click.option(
    "--heights",
    type=click.Choice(["ellipsoidal", "orthometric"]),
    help="height system (default: [export] heights)",
)
@click.option("--geoid", help="geoid grid for orthometric heights (default: EGM96)")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "metashape", "pix4d", "sbet"]),
    default="csv",
    show_default=True,
    help="the contract CSV, a Metashape or Pix4D reference file, or the scanner's SBET",
)
@click.option("--out", "out", required=True, help="file to write (sbet: and its .smrmsg)")
@click.option("--quiet", "-q", is_flag=True, help="print nothing but errors")
def export_cmd(
    output_dir: str,
    sensor: str,
    config_file: str | None,
    events: str | None,
    crs: str | None,
    heights: str | None,
    geoid: str | None,
    fmt: str,
    out: str,
    quiet: bool,
) -> None:
    """Products at a sensor from OUTPUT_DIR (a gnssins process output with its
    trajectory.sbet and .smrmsg): each event's position, omega-phi-kappa and
    roll/pitch/heading in the map frame with sigmas, or a scanner's full-rate SBET."""
    from gnssins.products import export as sensor_export

    notes: list[str] = []
    result = sensor_export.export(
        output_dir,
        sensor,
        out,
        config=config_file,
        events=events,
        fmt=fmt,  # type: ignore[arg-type]
        crs=crs,
        heights=heights,
        geoid=geoid,
        notes=notes,
    )
    if quiet:
        return
    for n in notes:
        click.echo(f"note: {n}")
    if isinstance(result, int):
        click.echo(f"{out}: {result} records at sensor {sensor} (and its .smrmsg)")
    else:
        click.echo(f"{out}: {sensor_export.describe(result)}")
        click.echo(f"  {result.frame}")


@cli.command(
    "gnss",
    short_help="raw rover/base logs (RINEX, u-blox) -> RTKLIB .pos (Debian's rtklib)",
    epilog=_examples(
        "gnssins gnss rover.05o --base base.05o --nav rover.05n --out rover.pos",
        "gnssins gnss rover.obs --base base.obs --base-position 48.2,16.37,220.5 --out r.pos",
        "gnssins gnss drone.ubx --mode single --out drone.pos",
    ),
)
@click.argument("rover")
@click.option("--out", "out", required=True, help="the .pos file to write")
@click.option("--base", help="base station observations (RINEX or a receiver log)")
@click.option(
    "--nav", multiple=True, help="navigation file (repeatable; default: beside the rover)"
)
@click.option(
    "--base-position",
    default="rinex",
    show_default=True,
    help="'rinex' (the base's header) or LAT,LON,H (deg, deg, m ellipsoidal)",
)
@click.option(
    "--mode",
    type=click.Choice(["kinematic", "static", "single"]),
    default="kinematic",
    show_default=True,
)
@click.option(
    "--solution",
    type=click.Choice(["combined", "forward", "backward"]),
    default="combined",
    show_default=True,
)
@click.option("--elevation-mask", type=float, default=15.0, show_default=True, help="deg")
@click.option("--systems", default="GREC", show_default=True, help="G R E C J S I letters")
@click.option(
    "--option",
    "extra",
    multiple=True,
    metavar="KEY=VALUE",
    help="any other RTKLIB option, e.g. pos1-frequency=l1 (repeatable)",
)
@click.option("--quiet", "-q", is_flag=True, help="print nothing but errors")
def gnss_cmd(
    rover: str,
    out: str,
    base: str | None,
    nav: tuple[str, ...],
    base_position: str,
    mode: str,
    solution: str,
    elevation_mask: float,
    systems: str,
    extra: tuple[str, ...],
    quiet: bool,
) -> None:
    """Process raw GNSS observations of ROVER (and a base) with RTKLIB into the .pos that
    gnssins process reads: RINEX 2/3, or a receiver log convbin converts (u-blox .ubx);
    kinematic, combined forward/backward and fix-and-hold unless told otherwise."""
    from gnssins.gnss import raw as gnss_raw

    options = {}
    for kv in extra:
        key, sep, value = kv.partition("=")
        if not sep or not key.strip():
            raise click.BadParameter(f"{kv!r}: KEY=VALUE", param_hint="--option")
        options[key.strip()] = value.strip()
    settings = gnss_raw.from_paths(
        rover,
        base,
        nav,
        base_position=base_position,
        mode=mode,
        solution=solution,
        elevation_mask_deg=elevation_mask,
        systems=systems,
        options=options,
    )
    summary = gnss_raw.run_rtklib(settings, out)
    if not quiet:
        for line in summary.lines():
            click.echo(line)


@cli.command(
    "tune",
    short_help="fit the configuration (noise, mounting, time offset) to its recording",
    epilog=_examples(
        "gnssins tune car.toml --out car.tuned.toml --report car-tune",
        "gnssins tune flight.toml --out flight.tuned.toml --workers 2 --quiet",
    ),
)
@click.argument("config")
@click.option("--out", "out", required=True, help="the tuned configuration to write (TOML)")
@click.option("--report", "report_dir", help="write report.html with the evidence here")
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    help="forward passes run in parallel (processes of a local Dask cluster; default: the "
    "CPU count)",
)
@click.option("--scheduler", help="run the forward passes on the Dask cluster at this address")
@click.option(
    "--objective",
    type=click.Choice(TUNE_OBJECTIVES),
    default="bridging",
    show_default=True,
    help="likelihood: the noise by the innovation log-likelihood alone; bridging: then "
    "searched for the prediction of GNSS withheld in windows (cross-validation)",
)
@click.option("--quiet", "-q", is_flag=True, help="print nothing but errors")
def tune_cmd(
    config: str,
    out: str,
    report_dir: str | None,
    workers: int | None,
    scheduler: str | None,
    objective: str,
    quiet: bool,
) -> None:
    """Fit CONFIG to the recording it names and write a complete configuration to OUT, each
    changed key commented with its old value and the evidence: the IMU mounting where
    [imu_mounting] rpy_deg = "estimate", the time offset where time_offset_s = "estimate",
    the antenna lever arm where [lever_arm] antenna_m = "estimate" (RTK-class GNSS), the
    rest detector, turn-on biases and white noise from the rests, the process and
    measurement noise by the innovation log-likelihood, then for bridging GNSS withheld in
    windows (docs/algorithms.md, "Tuning", "Tuning for bridging")."""
    import os
    from pathlib import Path

    from rich.console import Console
    from rich.table import Table

    from gnssins.tuning.tune import tune, write_tuned

    err = Console(stderr=True)
    show = not quiet and err.is_terminal
    tell = (lambda stage: err.print(f"[dim]tune: {stage}[/dim]")) if show else None
    result = tune(config, workers or os.cpu_count() or 1, tell, scheduler, objective)
    write_tuned(result, Path(config), Path(out))
    if report_dir:
        from gnssins.tuning.report import write_tune_report

        write_tune_report(report_dir, result, Path(config).name)
    if quiet:
        return
    from gnssins.tuning.tune import objectives_line, toml_value

    t = Table(title=f"gnssins tune {config}: {len(result.changes)} keys set")
    for head in ("key", "was", "now", "evidence"):
        t.add_column(head, overflow="fold")
    for c in result.changes:
        t.add_row(f"[{c.section}] {c.key}", toml_value(c.old), toml_value(c.new), c.evidence)
    con = Console(soft_wrap=True)
    con.print(t)
    for n in result.notes:
        con.print(f"note: {n}")
    both = objectives_line(result)
    if both is not None:
        con.print(both)
    g0, g1 = result.before.stats.get("gnss_position"), result.after.stats.get("gnss_position")
    if g0 and g1:
        con.print(
            f"GNSS positions (forward, tuning passes): rejected {g0[1]} -> {g1[1]} of {g1[0]}, "
            f"rms(normalized) {g0[2]:.2f} -> {g1[2]:.2f}"
        )
    c = result.consistency
    if c and "rms_sep_over_sigma" in c:
        r = c["rms_sep_over_sigma"]
        con.print(
            f"check, forward vs reverse: {c['horizontal_separation_rms_m']:.3f} m horizontal RMS, "
            f"rms(separation/sigma) position {max(r[0:3]):.2f}, velocity {max(r[3:6]):.2f}, "
            f"attitude {max(r[6:9]):.2f} (largest component)"
        )
    con.print(
        f"wrote {out} ({result.evaluations} forward passes in {result.seconds:.1f} s)"
        + (f"; report {report_dir}/report.html" if report_dir else "")
    )


@cli.command(
    "batch",
    short_help="many flights, each an independent process run, on Dask distributed",
    epilog=_examples(
        "gnssins batch flights/*.toml --out-root season --workers 2",
        "gnssins batch flights/*.toml --out-root season --scheduler tcp://10.0.0.5:8786",
    ),
)
@click.argument("configs", nargs=-1, required=True)
@click.option(
    "--out-root",
    help="each flight's folder is DIR/<config file stem>/ (default: each config's [output] "
    "dir); results.csv and results.json go here (default: the current folder)",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    help="worker processes of the local cluster (default: the CPU count)",
)
@click.option("--scheduler", help="run on the Dask cluster at this address instead")
@click.option("--quiet", "-q", is_flag=True, help="no progress bar and no table (errors only)")
def batch_cmd(
    configs: tuple[str, ...],
    out_root: str | None,
    workers: int | None,
    scheduler: str | None,
    quiet: bool,
) -> None:
    """Process every CONFIG as `gnssins process` does, as independent tasks on a Dask
    distributed cluster (a local one of --workers processes, or the one at --scheduler).
    A flight whose folder holds a finished result for the same config and inputs (content
    hash) is skipped, so an interrupted batch resumes. Exit status 1 if a flight failed,
    3 if none failed but a verdict did, else 0."""
    from rich.console import Console
    from rich.table import Table

    from gnssins.commands.batch import COLUMNS, exit_status, run_batch, write_results

    err = Console(stderr=True)
    show = not quiet and err.is_terminal

    def failed_line(r: dict[str, Any]) -> None:
        if r["status"] == "failed":
            err.print(f"gnssins batch: {r['flight']}: {r['message']}", soft_wrap=True)

    if show:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

        with Progress(
            "flights", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=err
        ) as bars:
            task = bars.add_task("flights", total=len(configs))

            def tell(r: dict[str, Any], done: int, total: int) -> None:
                bars.update(task, completed=done)
                failed_line(r)

            rows = run_batch(list(configs), out_root, workers, scheduler, tell)
    else:
        rows = run_batch(
            list(configs), out_root, workers, scheduler, lambda r, d, t: failed_line(r)
        )
    files = write_results(rows, out_root or ".")
    if not quiet:
        t = Table(title=f"gnssins batch: {len(rows)} flights")
        for c in COLUMNS[:7]:
            t.add_column(c, overflow="fold")
        for r in rows:
            t.add_row(*(str(r[c]) for c in COLUMNS[:7]))
        con = Console(soft_wrap=True)
        con.print(t)
        con.print(f"wrote {files[0]} and {files[1]}")
    status = exit_status(rows)
    if status:
        raise click.exceptions.Exit(status)


#: montecarlo's flight unless its simulate options say otherwise.
_MC_DEFAULTS = {"duration_s": 900.0, "rest_s": 120.0, "imu_rate_hz": 100.0}


@cli.command(
    "montecarlo",
    short_help="N seeds of simulate + process: are the filter's sigmas honest?",
    epilog=_examples(
        "gnssins montecarlo --runs 50 --out mc",
        "gnssins montecarlo --runs 200 --duration 1800 --imu-rate 200 --scheduler tcp://10.0.0.5:8786",
        "gnssins montecarlo --runs 20 --config tight-sim.json --coupling tight",
    ),
)
@click.option("--runs", type=click.IntRange(min=2), required=True, help="number of seeds")
@click.option("--out", default="montecarlo-out", show_default=True, help="output folder")
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    help="worker processes of the local cluster (default: the CPU count)",
)
@click.option("--scheduler", help="run on the Dask cluster at this address instead")
@click.option(
    "--imu-profile",
    type=click.Choice(["navigation", "tactical", "mems"]),
    default=None,
    help="sensor errors of an IMU grade (default: the paper's)",
)
@click.option(
    "--config",
    "config_file",
    help="JSON file of simulation parameters (as simulate's --config), under the flags",
)
@click.option(
    "--coupling",
    type=click.Choice(["loose", "tight"]),
    default="loose",
    show_default=True,
    help="tight: each satellite's ranges and carrier phases of the simulated raw "
    "observations (raw_nav in --config)",
)
@_sim_options
@click.option("--quiet", "-q", is_flag=True, help="print nothing but errors")
def montecarlo_cmd(
    runs: int,
    out: str,
    workers: int | None,
    scheduler: str | None,
    imu_profile: str | None,
    config_file: str | None,
    coupling: str,
    quiet: bool,
    **fields: Any,
) -> None:
    """Simulate RUNS flights (seeds from --seed, default 1; here --duration 900, --rest
    120 and --imu-rate 100 unless given, not simulate's defaults listed below), process
    each with the true error model
    on a Dask cluster, and report per state group the time-averaged NEES against its
    chi-square 95 % band and the runs' rms(error / sigma) (montecarlo.json, runs.csv,
    report.html)."""
    from pathlib import Path

    from rich.console import Console

    from gnssins.commands.montecarlo import run_montecarlo, write_montecarlo
    from gnssins.errors import InputError
    from gnssins.sim import SimConfig, load_sim_config, profile_errors

    cfg = load_sim_config(config_file) if config_file else SimConfig(**_MC_DEFAULTS)
    # The workers may run elsewhere than here: the navigation files by absolute path.
    for p in cfg.raw_nav:
        if not Path(p).is_file():
            raise InputError(f"raw_nav: {p}: no such navigation file")
    cfg.raw_nav = [str(Path(p).resolve()) for p in cfg.raw_nav]
    if imu_profile:
        for name, v in profile_errors(imu_profile).items():
            setattr(cfg, name, v)
    seed = fields.pop("seed", None)
    for name, v in fields.items():
        if v is not None:
            setattr(cfg, name, v)
    cfg.validate()
    err = Console(stderr=True)
    tell = None
    if not quiet and err.is_terminal:
        tell = lambda done, total: err.print(f"[dim]run {done} of {total}[/dim]")  # noqa: E731
    mc = run_montecarlo(cfg, runs, seed or 1, workers, scheduler, progress=tell, coupling=coupling)
    write_montecarlo(mc, cfg, out)
    if quiet:
        return
    con = Console(soft_wrap=True)
    con.print(f"gnssins montecarlo: {runs} runs in {mc.seconds:.1f} s")
    for g, s in mc.summary.items():
        r = s["rms_err_over_sigma"]
        lo, hi = s["band"]
        con.print(
            f"  {g:<9} mean NEES {s['mean_nees']:.2f} (95 % band {lo:.2f}-{hi:.2f}: "
            f"{'inside' if s['inside_band'] else 'OUTSIDE'}; {100 * s['epochs_in_band']:.0f} % "
            f"of epochs), rms(error/sigma) {r['mean']:.2f} ({r['p5']:.2f}-{r['p95']:.2f})"
        )
    con.print(f"wrote {out}/montecarlo.json, runs.csv, report.html")


@cli.command(
    "imu-noise",
    short_help="Allan deviation and Gauss-Markov fit of a static IMU record",
    epilog=_examples(
        "gnssins simulate --out static --static 21600 --imu-rate 100 --imu-format npz",
        "gnssins imu-noise static/imu.npz --lat 48.2 --plot allan.png --toml imu.toml",
    ),
)
@click.argument("imu_file")
@click.option(
    "--lat", "lat_deg", type=click.FloatRange(-90, 90), required=True, help="site latitude, deg"
)
@click.option(
    "--height", "height_m", type=float, default=0.0, show_default=True, help="site height, m"
)
@click.option(
    "--format",
    "fmt",
    # The input registry's (gnssins.run.inputs.STANDALONE_IMU_FORMATS), spelled out here
    # for a --help without NumPy; tests/test_imu_text.py checks they agree.
    type=click.Choice(IMU_NOISE_FORMATS),
    default="auto",
    show_default=True,
    help="IMU file format (text: laid out as [imu_text] of --config)",
)
@click.option(
    "--config", "config_file", help="processing config whose [imu_text] describes a text file"
)
@click.option("--rate-random-walk", is_flag=True, help="also fit a rate random walk")
@click.option("--plot", "plot_file", help="write the Allan curves with the fit (PNG)")
@click.option("--toml", "toml_file", help="write the [imu] snippet to this file")
@click.option("--quiet", "-q", is_flag=True, help="print nothing but errors")
def imu_noise(
    imu_file: str,
    lat_deg: float,
    height_m: float,
    fmt: str,
    config_file: str | None,
    rate_random_walk: bool,
    plot_file: str | None,
    toml_file: str | None,
    quiet: bool,
) -> None:
    """Characterize the noise of a static IMU record IMU_FILE: overlapping Allan deviation
    per axis, angle / velocity random walk, bias instability, first-order Gauss-Markov
    fit (IEEE Std 952), and the [imu] keys of the processing configuration."""
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from gnssins.config import load_config
    from gnssins.io._util import atomic_file
    from gnssins.run.inputs import read_imu_file
    from gnssins.tuning import noise

    imu = read_imu_file(imu_file, fmt, load_config(config_file) if config_file else None)
    axes = noise.characterize(imu, np.radians(lat_deg), height_m, rate_random_walk)
    snippet = noise.toml_snippet(axes)
    if plot_file:
        noise.plot(axes, plot_file)
    if toml_file:
        with atomic_file(toml_file) as tmp:
            tmp.write_text(snippet, encoding="utf-8")
    if quiet:
        return
    t = Table(title=f"IMU noise of {imu_file} ({imu.shape[0]} samples)")
    for head in (
        "axis",
        "random walk",
        "bias instability",
        "Gauss-Markov sigma",
        "correlation time",
    ):
        t.add_column(head)
    for row in noise.table_rows(axes):
        t.add_row(*row)
    out = Console(soft_wrap=True)
    out.print(t)
    out.print(snippet, markup=False, highlight=False)


@cli.command(
    short_help="deviations of a trajectory from a reference trajectory",
    epilog=_examples(
        "gnssins compare out/trajectory.csv vendor.sbet",
        "gnssins compare out/trajectory.sbet truth.csv --json",
        "gnssins compare a.csv b.csv --exact --plot deviations.png --segment line1 346000 346300",
    ),
)
@click.argument("traj")
@click.argument("reference")
@click.option("--exact", is_flag=True, help="only the epochs both have (no interpolation)")
@click.option("--json", "as_json", is_flag=True, help="print the statistics as JSON")
@click.option("--plot", "plot_file", help="draw the deviations over time (PNG)")
@click.option(
    "--segment",
    "segments",
    nargs=3,
    type=(str, float, float),
    multiple=True,
    metavar="NAME START END",
    help="a window of GPS seconds with its own statistics (repeatable; default: the static "
    "start, the motion, the static end)",
)
def compare_cmd(
    traj: str,
    reference: str,
    exact: bool,
    as_json: bool,
    plot_file: str | None,
    segments: tuple[tuple[str, float, float], ...],
) -> None:
    """TRAJ minus REFERENCE: north, east, up (m), velocity (m/s), roll, pitch, heading (mgon),
    RMS, mean, max and 95th percentile over the whole span and per segment. Either may be a
    trajectory CSV, an SBET or a KF-GINS .nav file."""
    import json

    from rich.console import Console
    from rich.table import Table

    from gnssins.errors import InputError
    from gnssins.run import compare as cmp

    try:
        c = cmp.compare(
            cmp.read_any_trajectory(traj),
            cmp.read_any_trajectory(reference),
            exact=exact,
            segments=[(n, a, b) for n, a, b in segments] or None,
        )
    except ValueError as e:
        raise InputError(f"{traj} vs {reference}: {e}") from None
    rep = c.report()
    if plot_file:
        cmp.plot(c, plot_file, title=f"{traj} - {reference}")
    if as_json:
        click.echo(json.dumps(rep, indent=2))
        return
    out = Console(soft_wrap=True)
    for seg, stats in rep.items():
        t = Table(title=f"{traj} - {reference}: {seg}")
        for head in ("component", "RMS", "mean", "max", "95 %"):
            t.add_column(head, justify="right" if head != "component" else "left")
        for name, v in stats.items():
            if name.endswith("_mgon"):
                cell = [
                    f"{v[k]:.3f} ({v[k] * 9e-4:.6f} deg)" for k in ("rms", "mean", "max", "p95")
                ]
            else:
                cell = [f"{v[k]:.4f}" for k in ("rms", "mean", "max", "p95")]
            t.add_row(name, *cell)
        out.print(t)
    out.print(f"{c.time.size} common epochs")


@contextlib.contextmanager
def _progress_bars(console: Any) -> Iterator[Callable[[str, int, int], None]]:
    """Rich progress bars for reading, the forward pass, the reverse pass with the
    smoothing, and writing; yields the callback for :func:`gnssins.run.process.process_file`."""
    from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeElapsedColumn

    labels = {
        "reading": "reading the inputs",
        "forward": "forward pass",
        "reverse": "reverse pass + smoothing",
        "writing": "writing the products",
    }
    with Progress(
        TextColumn("{task.description:<26}"),
        BarColumn(),
        TaskProgressColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=False,
    ) as bars:
        tasks: dict[str, Any] = {}

        def tell(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bars.add_task(labels.get(stage, stage), total=total)
            bars.update(tasks[stage], completed=done, total=total)

        yield tell


def _summary_table(s: dict[str, Any], result: Any, files: list[Any]) -> Any:
    from rich.table import Table

    t = Table(title="gnssins process", show_header=False, box=None, pad_edge=False)
    t.add_column(style="bold")
    t.add_column()
    m = s["measurements"]
    t.add_row("epochs", f"{s['epochs']} output epochs, {len(result.state_names)} states")
    t.add_row(
        "solution",
        s["solution"] + (f" ({s['smoothing_note']})" if s["smoothing_note"] else ""),
    )
    from gnssins.run.result import alignment_text, lever_arm_text, measurements_text

    t.add_row("measurements", measurements_text(m))
    if "lever_arm" in s:
        t.add_row("antenna lever arm", lever_arm_text(s["lever_arm"]))
    if "reverse_measurements" in s:
        t.add_row("reverse pass", measurements_text(s["reverse_measurements"]))

    for key, name in (("alignment", "alignment"), ("reverse_alignment", "reverse align.")):
        if key in s:
            t.add_row(name, alignment_text(s[key]))
    if "separation" in s:
        sep = s["separation"]
        t.add_row(
            "separation RMS",
            f"horizontal {sep['horizontal_m']['rms']:.4f} m, down {sep['down_m']['rms']:.4f} m, "
            f"heading {sep['heading_mgon']['rms']:.2f} mgon (forward - reverse)",
        )
    w = s.get("withheld_gnss", {})
    if w:
        t.add_row(
            "withheld GNSS",
            ", ".join(
                f"{name}: RMS {w[name]['rms_m']:.3f} m, max {w[name]['max_m']:.3f} m"
                for name in ("forward", "final")
                if name in w
            ),
        )
    t.add_row("filter time", f"{result.seconds:.2f} s")
    if result.verdict is not None:
        t.add_row("verdict", result.verdict.line())
    for note in result.input_notes:
        t.add_row("note", note)
    t.add_row("files", "\n".join(str(f) for f in files))
    return t


#: NumPy asks the kernel for transparent huge pages for every large array; where the
#: kernel then compacts memory at the page fault (THP ``defrag = madvise``, the kernel's
#: default) a fresh 0.4 GB IMU record took 1.1 s to fill on the development machine
#: instead of 0.15 s. The command line turns that off before NumPy is first imported
#: (a user's own choice in the environment is kept); docs/architecture.md.
_NUMPY_HUGEPAGE = ("NUMPY_MADVISE_HUGEPAGE", "0")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gnssins`` console script."""
    os.environ.setdefault(*_NUMPY_HUGEPAGE)
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        click.echo(cli.get_help(click.Context(cli, info_name="gnssins")), err=True)
        return EXIT_BAD_INPUT
    command = next((a for a in args if not a.startswith("-")), "")
    name = f"gnssins {command}".strip()
    try:
        rv = cli.main(args=args, prog_name="gnssins", standalone_mode=False)
        # Without standalone mode click returns the status of a click.exceptions.Exit.
        return int(rv) if isinstance(rv, int) else EXIT_OK
    except click.exceptions.Exit as e:
        return int(e.exit_code)
    except click.ClickException as e:  # usage errors: bad option, value, missing argument
        print(f"{name}: error: {e.format_message()}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except click.exceptions.Abort:
        print("gnssins: interrupted", file=sys.stderr)
        return EXIT_INTERNAL
    except FailedVerdictError as e:
        print(f"{name}: {e}", file=sys.stderr)
        return EXIT_FAILED_VERDICT
    except InternalError as e:  # a fault of gnssins' core (a panic), already one line
        print(f"{name}: {e}", file=sys.stderr)
        return EXIT_INTERNAL
    except GnssinsError as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:  # unreadable input, unwritable output folder, full disk
        print(f"{name}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("gnssins: interrupted", file=sys.stderr)
        return EXIT_INTERNAL
    except Exception as e:  # an internal error: still one line, and its own status
        print(f"{name}: internal error: {type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_INTERNAL


def console() -> NoReturn:
    """The ``gnssins`` console script: :func:`main`, then the exit without the
    interpreter's last garbage collection. That collection walks every object the
    imports made (about 0.1 s after a long ``process``, measured 0.09-0.13 s against
    0.04-0.06 s frozen); the objects are frozen out of it, everything else of the exit
    (atexit handlers, module teardown, flushing) runs as usual."""
    code = main()
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    console()
