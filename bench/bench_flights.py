"""`make bench`: the one table of whole runs. Five simulated flights (25 min at 200 Hz;
1, 2, 5 and 10 h at 1 kHz; `gnssins simulate --imu-format npz`) go through
`gnssins process` with their process.toml, report off (full-rate SBET, smrmsg and every
other product): wall time, CPU time (user + system) and peak resident memory of the
process, as the kernel accounts them for the child (`wait4`). Dirty pages are written out
(`sync`) before each run, so one run does not pay for the previous one's writes. Then the
2 h flight's input and output stages, timed on their own in a fresh interpreter.

`GNSSINS_BENCH_FLIGHTS=25min,2h` picks flights (the 10 h one needs about 15 GB of disk
and 2 minutes to simulate). The four at 1 kHz give the curve of peak memory against
flight length: the line through them and how far any departs from it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent / "gnssins"

#: name -> (duration s, rest s, IMU rate Hz)
FLIGHTS = {
    "25min": (1500.0, 120.0, 200.0),
    "1h": (3600.0, 600.0, 1000.0),
    "2h": (7200.0, 600.0, 1000.0),
    "5h": (18000.0, 600.0, 1000.0),
    "10h": (36000.0, 600.0, 1000.0),
}

STAGES = r"""
import json, sys, tempfile, time
t = time.perf_counter()
from gnssins.config import load_config
from gnssins.io.gnss import read_rtklib_pos
from gnssins.io.imu import read_imu
from gnssins.run.process import run, write_products
t_import = time.perf_counter() - t
d = sys.argv[1]
cfg = load_config(d + "/process.toml")
t = time.perf_counter(); imu = read_imu(d + "/imu.npz"); t_imu = time.perf_counter() - t
t = time.perf_counter(); gnss = read_rtklib_pos(d + "/gnss.pos"); t_pos = time.perf_counter() - t
r = run(cfg, imu, gnss)
with tempfile.TemporaryDirectory(dir=d) as out:
    t = time.perf_counter(); write_products(r, cfg, out); t_write = time.perf_counter() - t
print(json.dumps({"import": t_import, "imu": t_imu, "pos": t_pos, "write": t_write}))
"""


def simulate(folder: Path, duration: float, rest: float, rate: float) -> None:
    """The flight into ``folder``, with the report switched off in its process.toml."""
    subprocess.run(
        [
            str(BIN),
            "simulate",
            "--out",
            str(folder),
            "--duration",
            str(duration),
            "--rest",
            str(rest),
            "--imu-rate",
            str(rate),
            "--imu-format",
            "npz",
            "--truth-rate",
            "1",
            "-q",
        ],
        check=True,
    )
    toml = folder / "process.toml"
    toml.write_text(toml.read_text().replace("report = true", "report = false"))
    # The truth at every IMU epoch is not read by `process` (and is the largest file).
    (folder / "truth.npz").unlink(missing_ok=True)


def timed_process(folder: Path) -> dict[str, float]:
    """Wall, CPU and peak RSS of `gnssins process` on the flight in ``folder``."""
    os.sync()
    t = time.perf_counter()
    child = subprocess.Popen(
        [str(BIN), "process", str(folder / "process.toml"), "-q"], stdout=subprocess.DEVNULL
    )
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - t
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"gnssins process failed on {folder}")
    summary = json.loads((folder / "out" / "summary.json").read_text())
    return {
        "wall": wall,
        "cpu": usage.ru_utime + usage.ru_stime,
        "rss_gb": usage.ru_maxrss * 1024 / 1e9,
        "filter": summary["filter_seconds"],
        "spilled_gb": summary["smoother_spilled_bytes"] / 1e9,
        "sbet_gb": (folder / "out" / "trajectory.sbet").stat().st_size / 1e9,
    }


def main() -> None:
    """Simulates each flight into a temporary folder, times its processing, prints the
    table."""
    picked = os.environ.get("GNSSINS_BENCH_FLIGHTS", ",".join(FLIGHTS)).split(",")
    rows = []
    stages = None
    for name in picked:
        duration, rest, rate = FLIGHTS[name]
        with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as tmp:
            folder = Path(tmp) / name
            t = time.perf_counter()
            simulate(folder, duration, rest, rate)
            t_sim = time.perf_counter() - t
            r = timed_process(folder)
            rows.append((name, duration, rate, t_sim, r))
            if name == "2h":
                shutil.rmtree(folder / "out")
                out = subprocess.run(
                    [sys.executable, "-c", STAGES, str(folder)],
                    capture_output=True,
                    text=True,
                    check=True,
                    env={**os.environ, "NUMPY_MADVISE_HUGEPAGE": "0"},
                )
                stages = json.loads(out.stdout)
    print("gnssins process, report off (npz IMU, RTKLIB .pos, full-rate SBET + every product)")
    head = (
        f"{'flight':<8}{'samples':>11}{'wall s':>8}{'CPU s':>8}{'peak RSS GB':>13}"
        f"{'filter s':>10}{'spilled GB':>12}{'SBET GB':>9}{'simulate s':>12}"
    )
    print(head)
    for name, duration, rate, t_sim, r in rows:
        print(
            f"{name:<8}{duration * rate:>11.0f}{r['wall']:>8.1f}{r['cpu']:>8.1f}"
            f"{r['rss_gb']:>13.2f}{r['filter']:>10.1f}{r['spilled_gb']:>12.2f}"
            f"{r['sbet_gb']:>9.2f}{t_sim:>12.0f}"
        )
    hourly = [(d / 3600.0, r["rss_gb"]) for _, d, rate, _, r in rows if rate == 1000.0]
    if len(hourly) >= 2:
        # The curve of peak RSS against flight length at 1 kHz: its least-squares line.
        hours, rss = (np.array(v) for v in zip(*hourly, strict=True))
        slope, offset = np.polyfit(hours, rss, 1)
        worst = np.max(np.abs(rss - (offset + slope * hours)))
        print(
            f"peak RSS at 1 kHz: {offset:.3f} GB + {slope:.3f} GB per hour "
            f"(largest departure from that line {worst:.3f} GB)"
        )
    if stages is not None:
        print(
            f"2 h stages: imports {stages['import']:.2f} s, npz IMU read {stages['imu']:.2f} s, "
            f".pos read {stages['pos']:.2f} s, CSV/JSON products {stages['write']:.2f} s"
        )


if __name__ == "__main__":
    main()
