"""The ``gnssins`` command line.

Exit status: 0 success, 1 bad input (a one-line message naming the file, line or field),
2 internal error.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NoReturn

from gnssins.errors import GnssinsError
from gnssins.sim import IMU_FORMATS, SimConfig, load_sim_config, simulate, write_simulation

EXIT_OK = 0
EXIT_BAD_INPUT = 1
EXIT_INTERNAL = 2


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are bad input: one line, exit status 1."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def _positive(text: str) -> float:
    v = float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return v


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
    "--speed": ("speed_mps", float, "survey speed, m/s (default 50)"),
    "--bank": ("bank_deg", float, "bank in the turns, deg (default 25)"),
    "--line-duration": ("line_s", float, "nominal survey line duration, s (default 300)"),
    "--gnss-sigma-h": ("gnss_sigma_horizontal_m", float, "GNSS noise per horizontal axis, m"),
    "--gnss-sigma-v": ("gnss_sigma_vertical_m", float, "GNSS vertical noise, m"),
    "--outlier-fraction": ("outlier_fraction", float, "fraction of GNSS outliers 0..1"),
    "--window-start": ("window_start_s", float, "simulate from this time, s from the start"),
    "--window-end": ("window_end_s", float, "simulate up to this time, s from the start"),
}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of all sub-commands."""
    p = _Parser(prog="gnssins", description="Open GNSS/IMU integration for precise trajectories.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    demo = sub.add_parser(
        "demo",
        help="the paper's experiment: simulate, filter with 9 and 15 states, compare",
        description="Simulate the paper's 2 h helicopter survey flight, process it with the "
        "9-state and the 15-state filter and print their deviations from the exact truth.",
        epilog="examples:\n  gnssins demo\n  gnssins demo --out demo-out --duration 1800 "
        "--imu-rate 200",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    demo.add_argument("--out", default="demo-out", help="output folder (default demo-out)")
    demo.add_argument("--duration", type=_positive, default=7200.0, help="flight length, s")
    demo.add_argument("--imu-rate", type=_positive, default=1000.0, help="IMU rate, Hz")
    demo.add_argument("--seed", type=int, default=1, help="seed of the random draws")

    s = sub.add_parser(
        "simulate",
        help="simulate a helicopter survey flight with exact truth",
        description="Simulate a helicopter survey flight: exact truth, IMU increments with "
        "sensor errors, GNSS positions; writes IMU, GNSS, truth and parameter files.",
        epilog="examples:\n  gnssins simulate --out sim --duration 900 --rest 60 --imu-rate 200\n"
        "  gnssins simulate --out sim2 --outage 300 360 --outlier-fraction 0.01 --imu-format npz",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--config", help="JSON file of parameters (e.g. a simulation.json)")
    for flag, (name, typ, text) in _SIM_FLAGS.items():
        s.add_argument(flag, dest=name, type=typ, default=None, help=text)
    s.add_argument(
        "--lever-arm",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="IMU to antenna in the body frame (forward, right, down), m",
    )
    s.add_argument(
        "--outage",
        nargs=2,
        type=float,
        action="append",
        metavar=("START", "END"),
        help="GNSS outage window, s from the start (repeatable)",
    )
    s.add_argument("--error-free", action="store_true", help="no IMU sensor errors")
    s.add_argument("--imu-format", choices=IMU_FORMATS, default="both", help="IMU file format(s)")
    s.add_argument(
        "--truth-rate",
        type=_positive,
        default=100.0,
        help="rate of truth.csv, Hz (truth.npz has every IMU epoch; default 100)",
    )
    ini = sub.add_parser(
        "init",
        help="write a commented processing configuration",
        description="Write a commented processing configuration with the defaults of an IMU "
        "grade, pointing at the input files.",
        epilog="examples:\n  gnssins init flight.toml --imu imu.txt --gnss rover.pos\n"
        "  gnssins init drone.toml --imu imu.csv --gnss rover.pos --profile mems",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ini.add_argument("config", help="the TOML file to write")
    ini.add_argument("--imu", help="IMU file (default imu.txt)")
    ini.add_argument("--gnss", help="GNSS solution (default gnss.pos)")
    ini.add_argument(
        "--profile",
        choices=("navigation", "tactical", "mems"),
        default="navigation",
        help="IMU grade of the error model (default navigation: the paper's values)",
    )
    ini.add_argument("--force", action="store_true", help="overwrite an existing file")
    pr = sub.add_parser(
        "process",
        help="run the Kalman filter on an IMU record and a GNSS solution",
        description="Run the GNSS/IMU Kalman filter as configured in CONFIG.toml and write "
        "the trajectory and its diagnostics into the output folder.",
        epilog="examples:\n  gnssins process flight.toml\n  gnssins process sim/process.toml "
        "--out sim/result --quiet",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    pr.add_argument("config", help="TOML configuration (see docs/configuration.md)")
    pr.add_argument("--out", help="output folder (default: [output] dir of the config)")
    pr.add_argument(
        "--quiet", action="store_true", help="no progress bars and no summary (errors only)"
    )
    return p


def _cmd_init(a: argparse.Namespace) -> int:
    from gnssins.template import write_template

    p = write_template(a.config, a.profile, a.imu, a.gnss, a.force)
    print(f"wrote {p} ({a.profile}-grade IMU); edit it, then: gnssins process {p}")
    return EXIT_OK


def _cmd_process(a: argparse.Namespace) -> int:
    from rich.console import Console

    from gnssins.process import process_file, summary

    err = Console(stderr=True)
    show = not a.quiet and err.is_terminal
    if show:
        with _progress_bars(err) as tell:
            result, files = process_file(a.config, a.out, tell)
    else:
        result, files = process_file(a.config, a.out)
    if not a.quiet:
        Console(soft_wrap=True).print(_summary_table(summary(result), result, files))
    return EXIT_OK


@contextlib.contextmanager
def _progress_bars(console: Any) -> Iterator[Callable[[str, int, int], None]]:
    """Rich progress bars for reading, the forward pass, the reverse pass with the
    smoothing, and writing; yields the callback for :func:`gnssins.process.process_file`."""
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
    t.add_row(
        "measurements",
        f"GNSS {m['gnss_position']['used']} used, {m['gnss_position']['rejected']} rejected; "
        f"{m['zupt']['used']} zero-velocity updates",
    )
    if "alignment" in s and "aligned_deg" in s["alignment"]:
        al = s["alignment"]
        r, p, h = al["aligned_deg"]
        sr, sp, sh = al["aligned_sd_mgon"]
        t.add_row(
            "alignment",
            f"roll {r:.4f} pitch {p:.4f} heading {h:.4f} deg "
            f"(sd {sr:.1f} / {sp:.1f} / {sh:.1f} mgon)",
        )
    if "separation" in s:
        sep = s["separation"]
        t.add_row(
            "separation RMS",
            f"horizontal {sep['horizontal_m']['rms']:.4f} m, down {sep['down_m']['rms']:.4f} m, "
            f"heading {sep['heading_mgon']['rms']:.2f} mgon (forward - reverse)",
        )
    t.add_row("filter time", f"{result.seconds:.2f} s")
    for note in result.input_notes:
        t.add_row("note", note)
    t.add_row("files", "\n".join(str(f) for f in files))
    return t


def _cmd_demo(a: argparse.Namespace) -> int:
    from gnssins.demo import run_demo

    print(run_demo(out_dir=a.out, duration_s=a.duration, imu_rate_hz=a.imu_rate, seed=a.seed))
    print(f"\nfiles written to {a.out}/")
    return EXIT_OK


def _cmd_simulate(a: argparse.Namespace) -> int:
    cfg = load_sim_config(a.config) if a.config else SimConfig()
    for name, _, _ in _SIM_FLAGS.values():
        v = getattr(a, name)
        if v is not None:
            setattr(cfg, name, v)
    if a.lever_arm is not None:
        cfg.lever_arm_m = tuple(a.lever_arm)
    if a.outage:
        cfg.outages_s = [(w[0], w[1]) for w in a.outage]
    if a.error_free:
        cfg.sensor_errors = False
    result = simulate(cfg)
    files = write_simulation(result, a.out, imu_format=a.imu_format, truth_rate_hz=a.truth_rate)
    print(
        f"simulated {cfg.duration_s:.0f} s: {result.imu.shape[0]} IMU samples, "
        f"{len(result.gnss)} GNSS epochs ({int(result.gnss_outlier.sum())} outliers)"
    )
    for f in files:
        print(f"  {f}")
    return EXIT_OK


_COMMANDS = {
    "demo": _cmd_demo,
    "simulate": _cmd_simulate,
    "process": _cmd_process,
    "init": _cmd_init,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gnssins`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except GnssinsError as e:
        print(f"gnssins {args.command}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:  # unreadable input, unwritable output folder, full disk
        print(f"gnssins {args.command}: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("gnssins: interrupted", file=sys.stderr)
        return EXIT_INTERNAL
    except Exception as e:  # an internal error: still one line, and its own status
        print(f"gnssins {args.command}: internal error: {type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
