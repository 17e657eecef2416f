"""`make bench`: tight coupling's filter time against loose coupling's on 25 min at
200 Hz (the default helicopter flight cut to 1500 s, 120 s rests), GNSS at 5 Hz from the
raw observations of `tests/data/nav`'s GPS orbits with a 5 deg cutoff (9-11 satellites):
loose on RTKLIB's single points of those observations, tight on the observations
themselves, with their code and Doppler alone and with the carrier phases too; forward,
reverse and smoothed, the filter's own time (`filter_seconds`), the best of three. Goal:
tight at most 3x loose."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from gnssins import SimConfig, simulate, write_simulation
from gnssins.run.process import process_file

#: [gnss_raw] observables without and with the carrier phase.
OBSERVABLES = {
    False: '["pseudorange", "doppler"]',
    True: '["pseudorange", "doppler", "carrier_tdcp"]',
}
NAV = Path(__file__).resolve().parents[1] / "tests" / "data" / "nav"
NAV_FILE = NAV / "SkydelRINEX_S_20238959_7200S_GN.rnx"


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cfg = SimConfig(
            duration_s=1500.0,
            rest_s=120.0,
            imu_rate_hz=200.0,
            gps_week=2244,
            start_tow_s=36_600.0,
            raw_nav=[str(NAV_FILE)],
            raw_cutoff_deg=5.0,
            seed=4,
        )
        sim = simulate(cfg)
        write_simulation(sim, d, imu_format="npz", truth_rate_hz=None)
        counts = [
            line.split()[-1]
            for line in (d / "rover.obs").read_text().splitlines()
            if line[:1] == ">"
        ]
        text = (d / "process.toml").read_text().replace('gnss = "gnss.pos"\n', "")
        print(
            f"25 min at 200 Hz ({sim.imu.shape[0]} samples), {len(counts)} GNSS epochs, "
            f"{min(map(int, counts))}-{max(map(int, counts))} satellites"
        )
        seconds = {}
        for name, coupling, carrier in (
            ("loose", "loose", False),
            ("tight", "tight", False),
            ("tight+carrier", "tight", True),
        ):
            conf = d / f"{name}.toml"
            conf.write_text(
                text + f'\n[gnss_raw]\nrover = "rover.obs"\nnav = ["{NAV_FILE.name}"]\n'
                f'mode = "single"\nelevation_mask_deg = 5.0\ncoupling = "{coupling}"\n'
                f"observables = {OBSERVABLES[carrier]}\n"
            )
            runs = []
            for k in range(3):
                out = d / f"out-{name}-{k}"
                process_file(conf, out)
                runs.append(json.loads((out / "summary.json").read_text())["filter_seconds"])
            seconds[name] = min(runs)
            print(f"{name}: filter {min(runs):.2f} s (runs {', '.join(f'{s:.2f}' for s in runs)})")
        for name in ("tight", "tight+carrier"):
            print(f"{name} / loose: {seconds[name] / seconds['loose']:.2f} (goal <= 3)")


if __name__ == "__main__":
    main()
