"""`make bench`, Python side: the same 2 h, 1000 Hz flight through the Python API —
simulation (with the copy into numpy arrays), free-inertial mechanization including
input validation and the Euler-angle output, reading the record as text, and the forward
filter; and the start time of `gnssins --help`."""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gnssins import SimConfig, mechanize, simulate
from gnssins.io.imu import read_imu, write_kfgins_imu
from gnssins.run.process import run
from gnssins.sim import filter_config


def start_time(runs: int = 5) -> float:
    """Best wall time (s) of `gnssins --help` in a fresh interpreter."""
    best = float("inf")
    for _ in range(runs):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "gnssins", "--help"], capture_output=True, check=True)
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    """Times simulate() and mechanize() on the default flight and prints the figures."""
    print(f"gnssins --help start (best of 5)   {start_time():.3f} s")
    cfg = SimConfig()
    t = time.perf_counter()
    sim = simulate(cfg)
    t_sim = time.perf_counter() - t
    n = sim.imu.shape[0]
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        mechanize(sim.imu, sim.truth.state[0])
        best = min(best, time.perf_counter() - t)
    print(f"python simulate() default flight   {t_sim:.2f} s  ({n} samples)")
    print(f"python mechanize() (best of 3)     {best:.3f} s  ({n / best / 1e6:.2f} M samples/s)")
    # Reading the record as KF-GINS text (1 GB) and as a generic CSV of rates.
    with tempfile.TemporaryDirectory() as tmp:
        text = Path(tmp) / "imu.txt"
        t = time.perf_counter()
        write_kfgins_imu(text, sim.imu)
        t_write = time.perf_counter() - t
        t = time.perf_counter()
        back = read_imu(text)
        t_read = time.perf_counter() - t
        assert back.shape == sim.imu.shape
        del back
        size = text.stat().st_size / 1e9
        print(
            f"KF-GINS text IMU file ({size:.2f} GB): read {t_read:.2f} s "
            f"({n / t_read / 1e6:.2f} M lines/s); writing it took {t_write:.1f} s"
        )
    # The forward filter alone (whole runs with smoothing: bench_flights.py).
    for decimation in (1, 10):
        cfg = filter_config(sim.config, ["accel_bias", "gyro_drift"], decimation, smooth="off")
        t = time.perf_counter()
        r = run(cfg, sim.imu, sim.gnss)
        total = time.perf_counter() - t
        print(
            f"python run() forward, 15 states, every {decimation:>2}: core {r.seconds:.2f} s, "
            f"with arrays {total:.2f} s"
        )


if __name__ == "__main__":
    main()
