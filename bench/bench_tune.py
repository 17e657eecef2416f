"""`make bench`: `gnssins tune` on a 25 min 200 Hz record (the default helicopter flight
cut to 1500 s with 120 s rests, navigation-grade IMU, 5 Hz GNSS), from the config of
`gnssins init --profile navigation` with the white noise 3x wrong and "estimate" for the
mounting and the time offset; with 1 and 2 worker processes (goal: <= 60 s)."""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gnssins import SimConfig, simulate, write_simulation
from gnssins.commands.init import write_template


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        sim = simulate(SimConfig(duration_s=1500.0, rest_s=120.0, imu_rate_hz=200.0, seed=4))
        write_simulation(sim, d, imu_format="npz", truth_rate_hz=None)
        write_template(d / "init.toml", "navigation", str(d / "imu.npz"), str(d / "gnss.pos"))
        text = (d / "init.toml").read_text()
        for key, value in (
            ("rpy_deg", '"estimate"'),
            ("time_offset_s", '"estimate"'),
            ("antenna_m", str(list(sim.config.lever_arm_m))),
            ("gyro_arw_deg_per_sqrt_h", "0.006"),
            ("accel_vrw_mps_per_sqrt_h", "0.015"),
        ):
            text = re.sub(rf"(?m)^{key} = .*$", f"{key} = {value}", text)
        (d / "wrong.toml").write_text(text)
        print(f"tune, 25 min at 200 Hz ({sim.imu.shape[0]} samples, {len(sim.gnss)} GNSS epochs)")
        for workers in (1, 2):
            t0 = time.perf_counter()
            r = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "gnssins",
                    "tune",
                    str(d / "wrong.toml"),
                    "--out",
                    str(d / f"tuned{workers}.toml"),
                    "--workers",
                    str(workers),
                ],
                capture_output=True,
                text=True,
                check=True,
            )
            wall = time.perf_counter() - t0
            line = next(s for s in r.stdout.splitlines() if s.startswith("wrote"))
            print(f"  {workers} worker(s): {wall:.1f} s wall ({line.split('(', 1)[1].rstrip(')')})")


if __name__ == "__main__":
    main()
