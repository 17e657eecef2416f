"""`make bench`: `gnssins batch` of 16 flights of 25 min at 200 Hz (the default helicopter
flight cut to 1500 s, 120 s rests; every product but the report) on a local Dask cluster
of 1 and of 2 worker processes (goal: >= 1.8x with 2 on a 2-core machine), against the
same flight run by `process_file` in one process; the engine's overhead per flight is
the batch's wall time with one worker, less 16 in-process runs, over 16."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from gnssins import SimConfig, simulate, write_simulation
from gnssins.commands.batch import run_batch
from gnssins.engine import client
from gnssins.run.process import process_file

FLIGHTS = 16


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        sim = simulate(SimConfig(duration_s=1500.0, rest_s=120.0, imu_rate_hz=200.0, seed=4))
        write_simulation(sim, d / "data", imu_format="npz", truth_rate_hz=None)
        text = (d / "data" / "process.toml").read_text().replace("report = true", "report = false")
        configs = []
        for i in range(FLIGHTS):
            c = d / "data" / f"flight{i:02d}.toml"
            c.write_text(text)
            configs.append(str(c))
        process_file(configs[0], d / "warm")
        t0 = time.perf_counter()
        process_file(configs[0], d / "single")
        single = time.perf_counter() - t0
        t0 = time.perf_counter()
        with client(2):
            pass
        start = time.perf_counter() - t0
        print(
            f"batch, {FLIGHTS} flights of 25 min at 200 Hz ({sim.imu.shape[0]} samples each); "
            f"one flight in-process {single:.2f} s; local cluster of 2 up and down {start:.2f} s"
        )
        walls = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            rows = run_batch(configs, str(d / f"out{workers}"), workers=workers)
            walls[workers] = time.perf_counter() - t0
            assert all(r["status"] == "ok" for r in rows), rows
            print(
                f"  {workers} worker{'s' if workers > 1 else ''}: {walls[workers]:.1f} s wall, "
                f"{walls[workers] / FLIGHTS:.2f} s per flight"
            )
        overhead = (walls[1] - FLIGHTS * single) / FLIGHTS
        print(
            f"  speed-up with 2 workers {walls[1] / walls[2]:.2f}x (goal >= 1.8x); engine "
            f"overhead {overhead:.2f} s per flight (cluster start, hashing, staging)"
        )


if __name__ == "__main__":
    main()
