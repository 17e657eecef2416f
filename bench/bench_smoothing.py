"""`make bench`: forward + reverse + smoothing over the default 2 h, 1000 Hz flight the
way `gnssins process` runs it, with the smoothed solution written at every IMU epoch to
the binary product (trajectory.sbet + trajectory.smrmsg) and the arrays of the CSV products
at the default output rate. The IMU and GNSS files are read from disk in a fresh process,
whose peak resident memory is reported (the simulation itself is not counted)."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

from gnssins import SimConfig, simulate, write_simulation

CHILD = r"""
import json, os, sys, time
from gnssins.io.imu import read_imu
from gnssins.io.gnss import read_rtklib_pos as read_gnss
from gnssins.process import run
from gnssins.config import load_config
d = sys.argv[1]
cfg = load_config(d + "/process.toml")
t = time.perf_counter()
imu = read_imu(d + "/imu.npz")
gnss = read_gnss(d + "/gnss.pos")
t_read = time.perf_counter() - t
t = time.perf_counter()
r = run(cfg, imu, gnss, sbet=d + "/trajectory.sbet", smrmsg=d + "/trajectory.smrmsg")
wall = time.perf_counter() - t
# Peak resident memory of this process image (VmHWM; ru_maxrss would include the parent's
# memory from before the exec).
hwm = next(x for x in open("/proc/self/status") if x.startswith("VmHWM:"))
print(json.dumps({"read_s": t_read, "core_s": r.seconds, "run_s": wall, "smoothed": r.smoothed,
                  "epochs": len(r.trajectory),
                  "records": os.path.getsize(d + "/trajectory.sbet") // 136,
                  "max_rss_gb": int(hwm.split()[1]) * 1024 / 1e9}))
"""


def main() -> None:
    """Simulates the flight into a temporary folder and times a processing run on it."""
    sim = simulate(SimConfig())
    with tempfile.TemporaryDirectory() as tmp:
        write_simulation(sim, Path(tmp), imu_format="npz", truth_rate_hz=1.0)
        del sim
        out = subprocess.run(
            [sys.executable, "-c", CHILD, tmp], capture_output=True, text=True, check=True
        )
    r = json.loads(out.stdout)
    assert r["smoothed"]
    print(
        f"forward + reverse + smoothing, {r['records']} SBET records (every IMU epoch) and "
        f"{r['epochs']} output epochs in arrays: core {r['core_s']:.2f} s, with arrays "
        f"{r['run_s']:.2f} s; reading the files {r['read_s']:.2f} s; "
        f"peak RSS {r['max_rss_gb']:.2f} GB"
    )


if __name__ == "__main__":
    main()
