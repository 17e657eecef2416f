"""Tight coupling in the product (``[gnss_raw] coupling = "tight"``), end to end: a
simulated flight's raw observations (``SimConfig.raw_nav``: real broadcast GPS orbits,
tests/data/nav) written as RINEX 3, processed with RTKLIB's single points of the same
observations loosely coupled, and with each satellite's pseudorange and range rate in
the filter; both against the exact truth. The core's own tests (by IMU grade, a partial
sky) are in crates/gnssins-core/tests/tight_sim.rs."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnssins.config import load_config, per_axis
from gnssins.errors import InputError
from gnssins.io.gnss import satellite_name
from gnssins.run.process import process_file
from gnssins.sim import RAW_ERROR_HEADER, SimConfig, profile_errors, simulate, write_simulation

from .truth import position_per_axis

#: The white-noise keys of [imu] (3x off in the tune test).
WHITE_NOISE = ("gyro_arw_deg_per_sqrt_h", "accel_vrw_mps_per_sqrt_h")

#: [gnss_raw] observables without and with the carrier phase.
OBSERVABLES = {
    False: '["pseudorange", "doppler"]',
    True: '["pseudorange", "doppler", "carrier_tdcp"]',
}
NAV = Path(__file__).parent / "data" / "nav" / "SkydelRINEX_S_20238959_7200S_GN.rnx"


def _config(folder: Path, coupling: str, nav: str = NAV.name, carrier: bool = True) -> Path:
    """The simulation's process.toml with its GNSS from the raw observations."""
    text = (folder / "process.toml").read_text(encoding="utf-8")
    text = text.replace('gnss = "gnss.pos"\n', "")
    text += (
        f'\n[gnss_raw]\nrover = "rover.obs"\nnav = ["{nav}"]\nmode = "single"\n'
        f'elevation_mask_deg = 10.0\ncoupling = "{coupling}"\n'
        f"observables = {OBSERVABLES[carrier]}\n"
        # The simulation's codes have white errors alone: their true model.
        "range_error_sd_m = 0.0\n"
    )
    path = folder / f"{coupling}{'' if carrier else '-code'}.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """15 min at 200 Hz from 2023-01-08 10:10 GPST, 8-9 GPS satellites at 5 Hz."""
    assert shutil.which("rnx2rtkp"), "Debian's rtklib package is needed (.ci/run installs it)"
    cfg = SimConfig(
        duration_s=900.0,
        rest_s=120.0,
        imu_rate_hz=200.0,
        gps_week=2244,
        start_tow_s=36_600.0,
        raw_nav=[str(NAV)],
        seed=3,
    )
    folder = tmp_path_factory.mktemp("tight") / "data"
    write_simulation(simulate(cfg), folder, imu_format="npz")
    return folder


def _errors(out: Path) -> tuple[float, float]:
    """Horizontal (m) and velocity (m/s) RMS of the final solution against the truth."""
    c = json.loads((out / "comparison.json").read_text())["all"]
    vel = np.sqrt(sum(c[k]["rms"] ** 2 for k in ("vn_mps", "ve_mps", "vd_mps")))
    return c["horizontal_m"]["rms"], float(vel)


def test_tight_beats_loose_on_rtklib_single_points(flight: Path) -> None:
    """Loose on RTKLIB's single points, tight on the code and Doppler alone, tight with
    the carrier phases too: each better than the one before."""
    results = {}
    for coupling, carrier in (("loose", False), ("tight", False), ("tight", True)):
        out = flight / f"out-{coupling}{'-carrier' if carrier else ''}"
        process_file(
            _config(flight, coupling, carrier=carrier), out, reference=flight / "truth.csv"
        )
        results[coupling, carrier] = (_errors(out), out)
    (hl, vl), _ = results["loose", False]
    (ht, vt), code = results["tight", False]
    (hc, vc), out = results["tight", True]
    print(
        f"horizontal loose {hl:.3f} m, tight {ht:.3f} m, with the carrier {hc:.3f} m; "
        f"velocity {vl:.5f} / {vt:.5f} / {vc:.5f} m/s"
    )
    assert ht < hl and vt < vl
    assert hc < ht and vc < vt
    assert ht < 0.06 and hc < 0.035
    used = json.loads((code / "summary.json").read_text())["measurements"]["gnss_carrier_delta"]
    assert used == {"used": 0, "rejected": 0}
    summary = json.loads((out / "summary.json").read_text())
    g = summary["satellites"]["G"]
    print(g)
    assert g["satellites"] >= 8
    for kind in ("gnss_pseudorange", "gnss_range_rate"):
        assert g[kind]["used"] > 8 * 4000
        assert g[kind]["rejected"] < 0.001 * g[kind]["used"]
    # A difference per satellite and second in each pass, none refused (no slips).
    assert g["gnss_carrier_delta"]["used"] > 8 * 700
    assert g["gnss_carrier_delta"]["rejected"] < 0.001 * g["gnss_carrier_delta"]["used"]
    assert "rx_clock_bias" in summary["states"]
    # innovations.csv: a line per satellite and observable (DESIGN.md's columns first).
    lines = (out / "innovations.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("time_s,kind,satellite,nu,sd,normalized,accepted")
    rows = [line.split(",") for line in lines[1:]]
    sats = {r[2] for r in rows if r[1] == "gnss_carrier_delta"}
    assert len(sats) == g["satellites"] and all(s[0] == "G" and len(s) == 3 for s in sats)
    assert sum(r[1] == "gnss_pseudorange" for r in rows) == g["gnss_pseudorange"]["used"]
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "carrier differences used" in page and "Sky plot" in page
    assert summary["measurements"]["gnss_position"]["used"] == 0
    assert any("tight coupling" in n for n in summary["input_notes"])


def test_tight_refuses_navigation_without_the_hours(flight: Path, tmp_path: Path) -> None:
    """A navigation file whose ephemerides are not those of the observations' hours, and
    an observation file the core cannot read: one line naming the file."""
    folder = tmp_path / "data"
    shutil.copytree(flight, folder, ignore=shutil.ignore_patterns("out-*"))
    text = NAV.read_text(encoding="ascii")
    header, _, _ = text.partition("END OF HEADER")
    (folder / "empty.rnx").write_text(header + "END OF HEADER\n", encoding="ascii")
    with pytest.raises(InputError, match=r"no nav data|no GPS, Galileo or BeiDou ephemeris") as e:
        process_file(_config(folder, "tight", nav="empty.rnx"), folder / "o1")
    assert "\n" not in str(e.value)
    (folder / "rover.obs").write_text("not rinex\n", encoding="ascii")
    with pytest.raises(InputError) as e:
        process_file(_config(folder, "tight"), folder / "o2")
    assert "rover.obs" in str(e.value) and "\n" not in str(e.value)
    assert not (folder / "o1").exists() and not (folder / "o2").exists()


def test_epochs_with_blank_padded_fields_are_read(flight: Path, tmp_path: Path) -> None:
    """RINEX 3 asks for zero-padded epoch fields; Emlid's convbin writes ``> 2023  6 29``.
    Both RTKLIB's header check and the core's reader take them."""
    from gnssins.gnss.raw import read_rinex_header

    text = (flight / "rover.obs").read_text(encoding="ascii")
    blank = text.replace("> 2023 01 08 10 ", "> 2023  1  8 10 ")
    assert blank != text
    path = tmp_path / "blank.obs"
    path.write_text(blank, encoding="ascii")
    a, b = read_rinex_header(flight / "rover.obs"), read_rinex_header(path)
    assert (b.first, b.last, b.interval_s) == (a.first, a.last, a.interval_s)


def test_tune_fits_a_tight_config_to_its_ranges(tmp_path: Path) -> None:
    """tune on a tight config: its passes take the satellites' ranges with the
    candidate's sigmas; from a tactical flight's config with the pseudorange, range-rate
    and carrier sigmas 3x too large and the IMU white noise 3x too small, the likelihood
    brings the sigmas back to within 15 % of the simulated ones, the tuned solution is
    no worse than the true model's by more than a tenth and its sigmas as honest; bridging,
    which cannot withhold ranges, is said to be left out."""
    from gnssins.tuning.tune import tune, write_tuned

    cfg = SimConfig(
        duration_s=420.0,
        rest_s=60.0,
        imu_rate_hz=50.0,
        gps_week=2244,
        start_tow_s=36_600.0,
        raw_nav=[str(NAV)],
        seed=8,
        **profile_errors("tactical"),
    )
    folder = tmp_path / "data"
    write_simulation(simulate(cfg), folder, imu_format="npz")
    shutil.copyfile(NAV, folder / NAV.name)
    true = _config(folder, "tight")
    out_true = folder / "out-true"
    process_file(true, out_true)
    lines = []
    for line in true.read_text().splitlines():
        key, _, value = line.partition(" = ")
        if key in WHITE_NOISE:
            line = f"{key} = {float(value) / 3.0!r}"
        lines.append(line)
    wrong = "\n".join(lines) + "\n"
    wrong += "pseudorange_sd_m = 1.5\nrange_rate_sd_mps = 0.15\ncarrier_sd_m = 0.009\n"
    (folder / "wrong.toml").write_text(wrong)
    result = tune(folder / "wrong.toml", workers=1)
    write_tuned(result, folder / "wrong.toml", folder / "tuned.toml")
    tuned = load_config(folder / "tuned.toml").gnss_raw
    assert tuned is not None
    print({k: getattr(tuned, k) for k in ("pseudorange_sd_m", "range_rate_sd_mps", "carrier_sd_m")})
    # Each within 15 % (3-5 % measured). The likelihood takes an epoch's satellites by
    # their sequential terms: summed as if apart (their marginal variances, the rows
    # sharing the clock and the carrier's copies) the carrier's came out 1.53x.
    assert abs(tuned.pseudorange_sd_m / 0.5 - 1.0) < 0.15
    assert abs(tuned.range_rate_sd_mps / 0.05 - 1.0) < 0.15
    assert abs(tuned.carrier_sd_m / 0.003 - 1.0) < 0.15
    assert any("bridging: not with tight coupling" in n for n in result.notes)
    out = folder / "out-tuned"
    process_file(folder / "tuned.toml", out)
    (rms_true, z_true), (rms, z) = (
        position_per_axis(out_true, folder / "truth.csv"),
        position_per_axis(out, folder / "truth.csv"),
    )
    print(
        f"true model RMS {rms_true.round(3)} m, rms(err/sd) {z_true.round(2)}; "
        f"tuned {rms.round(3)} m, {z.round(2)}"
    )
    assert np.linalg.norm(rms) < 1.1 * np.linalg.norm(rms_true) + 0.005
    # As honest as the true model is on this flight (one realization).
    assert np.all(np.abs(z / z_true - 1.0) < 0.25) and np.all(z < 1.6)


def test_withheld_windows_are_refused_with_tight_coupling(flight: Path, tmp_path: Path) -> None:
    """GNSS withheld in windows would leave the ranges in: refused, not scored falsely."""
    from gnssins.errors import FileFormatError

    conf = _config(flight, "tight")
    text = conf.read_text(encoding="utf-8").replace(
        "withhold_gnss_every_s = 0.0", "withhold_gnss_every_s = 60.0"
    )
    path = flight / "withheld.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(FileFormatError, match=r"withhold_gnss_\*: not with \[gnss_raw\] coupling"):
        process_file(path, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_batch_runs_a_tight_config(flight: Path, tmp_path: Path) -> None:
    """`gnssins batch` on a tight config (a local cluster of one worker): the flight's row
    counts the satellites' measurements the filter used as its GNSS."""
    import subprocess
    import sys

    conf = _config(flight, "tight")
    args = ["batch", str(conf), "--out-root", str(tmp_path), "--workers", "1", "-q"]
    r = subprocess.run(
        [sys.executable, "-m", "gnssins", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    (row,) = json.loads((tmp_path / "results.json").read_text())
    summary = json.loads((tmp_path / "tight" / "summary.json").read_text())
    g = summary["satellites"]["G"]
    kinds = ("gnss_pseudorange", "gnss_range_rate", "gnss_carrier_delta")
    assert row["status"] == "ok" and row["gnss_used"] == sum(g[k]["used"] for k in kinds)
    assert row["gnss_used"] > 2 * 8 * 4000


def test_rinex_2_observations_give_the_same_trajectory(flight: Path, tmp_path: Path) -> None:
    """The rover's observations as RINEX 2.11 (convbin's conversion of the simulated
    RINEX 3), and the navigation file as it is: turned back into RINEX 3 for the core,
    the same trajectory to the last digit."""
    import subprocess

    folder = tmp_path / "data"
    shutil.copytree(flight, folder, ignore=shutil.ignore_patterns("out-*"))
    two = folder / "rover2.obs"
    args = ["convbin", "-r", "rinex", "-v", "2.11", "-od", "-os", "-o", str(two)]
    subprocess.run([*args, str(folder / "rover.obs")], capture_output=True, check=True, timeout=60)
    assert two.read_text(encoding="ascii").startswith("     2.11")
    three = _config(folder, "tight")
    text = three.read_text(encoding="utf-8").replace('rover = "rover.obs"', 'rover = "rover2.obs"')
    (folder / "two.toml").write_text(text, encoding="utf-8")
    process_file(three, folder / "o3")
    process_file(folder / "two.toml", folder / "o2")
    a, b = ((folder / o / "trajectory.csv").read_bytes() for o in ("o3", "o2"))
    assert a == b


def test_observables_choose_what_is_used(flight: Path, tmp_path: Path) -> None:
    """`[gnss_raw] observables`: the pseudoranges alone use no Doppler and no carrier;
    without the pseudoranges a config is refused in one line naming the key."""
    from gnssins.config import load_config

    folder = tmp_path / "data"
    shutil.copytree(flight, folder, ignore=shutil.ignore_patterns("out-*"))
    base = _config(folder, "tight").read_text(encoding="utf-8")
    alone = folder / "alone.toml"
    alone.write_text(base.replace(OBSERVABLES[True], '["pseudorange"]'), encoding="utf-8")
    process_file(alone, folder / "o")
    g = json.loads((folder / "o" / "summary.json").read_text())["satellites"]["G"]
    assert g["gnss_pseudorange"]["used"] > 8 * 4000
    assert g["gnss_range_rate"]["used"] == g["gnss_carrier_delta"]["used"] == 0
    bad = folder / "bad.toml"
    bad.write_text(base.replace(OBSERVABLES[True], '["doppler"]'), encoding="utf-8")
    with pytest.raises(InputError, match="observables") as e:
        load_config(bad)
    assert "\n" not in str(e.value) and "pseudorange" in str(e.value)


def test_simulate_raw_gnss_and_a_sky_mask_from_the_command_line(tmp_path: Path) -> None:
    """`gnssins simulate --raw-gnss NAV --sky-mask MASK` (DESIGN.md's contract): the
    flight at the navigation file's hours, rover.obs beside it, the mask's blockages (one
    for a window, one for the whole flight); a bad mask line refused naming it."""
    import subprocess
    import sys

    mask = tmp_path / "mask.txt"
    mask.write_text("240 180 75 380 440\n# a building\n90 120 30\n", encoding="utf-8")
    args = [sys.executable, "-m", "gnssins", "simulate", "--duration", "400", "--rest", "60"]
    args += ["--imu-rate", "50", "--raw-gnss", str(NAV), "--quiet"]
    r = subprocess.run(
        [*args, "--out", str(tmp_path / "s"), "--sky-mask", str(mask)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    c = json.loads((tmp_path / "s" / "simulation.json").read_text())["config"]
    assert (c["gps_week"], c["start_tow_s"]) == (2244, 36_600.0)
    assert c["raw_blockages"] == [
        [380.0, 440.0, 240.0, 180.0, 75.0],
        [0.0, 400.0, 90.0, 120.0, 30.0],
    ]
    obs = (tmp_path / "s" / "rover.obs").read_text(encoding="ascii")
    assert obs.startswith("     3.04") and "G    4 C1C L1C D1C S1C" in obs
    mask.write_text("240 180 75\n90 x 30\n", encoding="utf-8")
    r = subprocess.run(
        [*args, "--out", str(tmp_path / "t"), "--sky-mask", str(mask)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1 and "mask.txt" in r.stderr and "line 2" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "t").exists()
    r = subprocess.run(
        [*args, "--out", str(tmp_path / "u"), "--raw-systems", "GX"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1 and "--raw-systems 'GX': X is not G, R, E or C" in r.stderr, r.stderr
    assert not (tmp_path / "u").exists()


def test_a_simulated_base_station_gives_rtklib_a_fixed_solution(tmp_path: Path) -> None:
    """`gnssins simulate --raw-gnss NAV --base-offset E N U` (DESIGN.md's contract): a
    base station's observations (its true position in the header, a clock of its own)
    beside the rover's; RTKLIB's kinematic solution of the pair fixes its ambiguities and
    lands on the antenna's truth to centimetres (measured 2026-12-21: 86 % fixed, 1.5 cm
    horizontal RMS, 2.6 cm up)."""
    import subprocess
    import sys

    from gnssins.io.gnss import read_rtklib_pos

    out = tmp_path / "s"
    args = ["simulate", "--duration", "600", "--rest", "60", "--imu-rate", "50", "--quiet"]
    args += ["--raw-gnss", str(NAV), "--base-offset", "500", "300", "0", "--out", str(out)]
    r = subprocess.run([sys.executable, "-m", "gnssins", *args], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    head = (out / "base.obs").read_text(encoding="ascii").split("END OF HEADER")[0]
    xyz = next(line for line in head.splitlines() if "APPROX POSITION XYZ" in line)
    assert np.linalg.norm([float(v) for v in xyz.split()[:3]]) > 6.3e6
    args = ["gnss", "rover.obs", "--base", "base.obs", "--nav", NAV.name, "--out", "rtk.pos"]
    r = subprocess.run(
        [sys.executable, "-m", "gnssins", *args], cwd=out, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    g = read_rtklib_pos(out / "rtk.pos")
    t = np.genfromtxt(out / "gnss_truth.csv", delimiter=",", names=True)
    i = np.searchsorted(t["time_s"], g.time_s - 1e-6)
    assert np.all(np.abs(t["time_s"][i] - g.time_s) < 1e-3)
    lat = np.radians(t["lat_deg"][i])
    dn = (g.lat_rad - lat) * 6_378_137.0
    de = (g.lon_rad - np.radians(t["lon_deg"][i])) * 6_378_137.0 * np.cos(lat)
    fixed = g.quality == 1
    h = np.sqrt(np.mean((dn**2 + de**2)[fixed]))
    print(f"fixed {fixed.mean():.3f}, horizontal RMS {h:.4f} m")
    assert fixed.mean() > 0.7 and h < 0.03


def _c1c(obs: str, field: int = 0) -> dict[tuple[float, str], float]:
    """Every satellite's C1C of a simulated rover.obs (the first field), or its field
    ``field`` (2: D1C, Hz, where the file has carrier phases), by epoch and name."""
    start = 3 + 16 * field
    out: dict[tuple[float, str], float] = {}
    t = 0.0
    for line in obs.split("END OF HEADER", 1)[1].splitlines()[1:]:
        if line.startswith(">"):
            f = line[2:].split()
            t = int(f[3]) * 3600 + int(f[4]) * 60 + float(f[5])
        else:
            out[(t, line[:3])] = float(line[start : start + 14])
    return out


#: The simulated flight of the multipath tests (10 min at 50 Hz, navigation grade).
MULTIPATH_FLIGHT = {
    "duration_s": 600.0,
    "rest_s": 60.0,
    "imu_rate_hz": 50.0,
    "gps_week": 2244,
    "start_tow_s": 36_600.0,
    "raw_nav": [str(NAV)],
    "seed": 5,
}
#: The errors the filter's white code model lacks: 0.8 m multipath (30 s) and an
#: ionosphere 30 % off the broadcast one.
MULTIPATH = {"raw_multipath_sd_m": 0.8, "raw_multipath_time_s": 30.0, "raw_iono_error": 0.3}


@pytest.fixture(scope="module")
def multipath_flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    sim = simulate(SimConfig(**MULTIPATH_FLIGHT, **MULTIPATH))
    folder = tmp_path_factory.mktemp("multipath") / "data"
    write_simulation(sim, folder, imu_format="npz")
    shutil.copyfile(NAV, folder / NAV.name)
    return folder, sim


def test_the_codes_correlated_error_keeps_the_sigmas_honest(multipath_flight) -> None:
    """With multipath and an ionosphere error the filter's white code model lacks, the
    tight solution's sigmas are its precision alone without the range-error block
    (range_error_sd_m = 0: rms(error / sigma) far above 1); with it ([1.2, 1.2, 2.4] m,
    300 s: the multipath's 0.8 m at the zenith over the satellites' elevations, twice that
    in the vertical as the default has it, the ionosphere's error nearly constant) they
    cover the error, and the error is smaller too."""
    folder, _ = multipath_flight
    found = {}
    for sd in ("0.0", "[1.2, 1.2, 2.4]"):
        conf = _config(folder, "tight")
        text = conf.read_text().replace("range_error_sd_m = 0.0", f"range_error_sd_m = {sd}")
        conf.write_text(text + "range_error_time_s = 300.0\n")
        out = folder / f"out-range-error-{len(found)}"
        process_file(conf, out)
        found[sd] = position_per_axis(out, folder / "truth.csv")
        rms, z = found[sd]
        print(f"range_error_sd_m {sd}: RMS {rms.round(3)} m, rms(err/sd) {z.round(2)}")
    (err_white, z_white), (err, z) = found["0.0"], found["[1.2, 1.2, 2.4]"]
    assert np.max(z_white) > 5.0
    assert np.all(z < 1.5) and np.all(z > 0.3)
    assert np.linalg.norm(err) < np.linalg.norm(err_white)


def test_tune_fits_the_codes_correlated_error(multipath_flight) -> None:
    """tune on the multipath flight from the default range-error model ([1, 1, 2] m,
    300 s): the likelihood raises its sigma and the pseudoranges' (the per-satellite
    multipath, 30 s, is not the position-domain offset the block is: both take a share);
    the tuned solution is more accurate than the default's and its sigmas cover its
    error (horizontally with room: 0.4 / 0.3 measured, the vertical 0.95)."""
    from gnssins.tuning.tune import tune, write_tuned

    folder, _ = multipath_flight
    conf = _config(folder, "tight")
    conf.write_text(conf.read_text().replace("range_error_sd_m = 0.0\n", ""))
    default = load_config(conf).gnss_raw
    assert default is not None and default.range_error_sd_m == (1.0, 1.0, 2.0)
    result = tune(conf, workers=1)
    write_tuned(result, conf, folder / "tuned-range-error.toml")
    tuned = load_config(folder / "tuned-range-error.toml").gnss_raw
    assert tuned is not None
    print(tuned.range_error_sd_m, tuned.range_error_time_s, tuned.pseudorange_sd_m)
    assert per_axis(tuned.range_error_sd_m)[0] > 1.0 and tuned.pseudorange_sd_m > 0.5
    found = {}
    for name, c in (("default", conf), ("tuned", folder / "tuned-range-error.toml")):
        process_file(c, folder / f"out-{name}")
        found[name] = position_per_axis(folder / f"out-{name}", folder / "truth.csv")
        print(name, [a.round(3) for a in found[name]])
    (rms_default, _), (rms, z) = found["default"], found["tuned"]
    assert np.linalg.norm(rms) < np.linalg.norm(rms_default)
    assert np.all(z < 1.3)


def test_multipath_and_the_ionosphere_s_error_are_in_the_observations_and_their_truth(
    multipath_flight, tmp_path: Path
) -> None:
    """SimConfig.raw_multipath_sd_m / raw_multipath_time_s / raw_iono_error: the
    pseudoranges of the same flight with and without them differ by exactly the multipath
    and the extra ionosphere rover_errors.csv gives (to RINEX's millimetre); the
    multipath's size over sin(el) and its correlation over an epoch are the configured
    ones; the noise columns are the configured white noise (DESIGN.md: the truth of every
    observation's errors beside them)."""
    folder, mp = multipath_flight
    plain = simulate(SimConfig(**MULTIPATH_FLIGHT))
    e = np.genfromtxt(folder / "rover_errors.csv", delimiter=",", names=True, dtype=None)
    assert len(e) > 20_000 and e.dtype.names[:3] == ("time_s", "satellite", "elevation_deg")
    a, b = _c1c(plain.raw_rinex or ""), _c1c(mp.raw_rinex or "")
    assert a.keys() == b.keys() and len(a) == len(e)
    # The extra ionosphere is 0.3 of the broadcast one the row gives (1.3 times it).
    keys = [(float(t) % 86_400.0, str(s)) for t, s in zip(e["time_s"], e["satellite"], strict=True)]
    diff = np.array([b[k] - a[k] for k in keys])
    want = e["multipath_m"] + e["iono_m"] * (0.3 / 1.3)
    assert np.max(np.abs(diff - want)) < 1.5e-3
    sin_el = np.sin(np.radians(e["elevation_deg"]))
    assert abs(np.std(e["multipath_m"] * sin_el) / 0.8 - 1.0) < 0.15
    assert abs(np.std(e["pseudorange_noise_m"] * sin_el) / 0.5 - 1.0) < 0.03
    assert abs(np.std(e["carrier_noise_m"] * sin_el) / 0.003 - 1.0) < 0.03
    # Correlation over one 0.2 s epoch of one satellite's multipath: exp(-0.2 / 30).
    g05 = e[e["satellite"] == e["satellite"][0]]
    z = g05["multipath_m"] * np.sin(np.radians(g05["elevation_deg"]))
    step = np.corrcoef(z[:-1], z[1:])[0, 1]
    assert abs(step - np.exp(-0.2 / 30.0)) < 2e-3
    # The receiver clock is the simulation's own truth at each epoch.
    assert mp.raw_clock is not None
    times = np.unique(e["time_s"])
    assert times.size == len(mp.raw_clock)
    k = np.searchsorted(times, e["time_s"])
    np.testing.assert_allclose(e["clock_bias_m"], mp.raw_clock[k, 0], atol=1e-6)
    np.testing.assert_allclose(e["clock_drift_mps"], mp.raw_clock[k, 1], atol=1e-6)


def test_c_n0_weighting_follows_the_signal_strength(tmp_path: Path) -> None:
    """Noise by the strength recorded (SimConfig.raw_weighting = "cn0": 10^((50 - S) / 20)
    times the zenith sigma, S = 30 + 20 sin(el)): weighted by C/N0 with that reference
    (``weighting = "cn0"``, the true model) the pseudoranges' normalized innovations have
    an RMS of 1 and the solution's sigmas are honest; weighted by elevation (low
    satellites 1.6x noisier at 30 deg than 1 / sin(el) says) they are not."""
    cfg = SimConfig(**{**MULTIPATH_FLIGHT, "duration_s": 400.0}, raw_weighting="cn0")
    folder = tmp_path / "data"
    write_simulation(simulate(cfg), folder, imu_format="npz")
    shutil.copyfile(NAV, folder / NAV.name)
    found = {}
    for weighting in ("elevation", "cn0"):
        conf = _config(folder, "tight")
        conf.write_text(
            conf.read_text() + f'weighting = "{weighting}"\ncn0_reference_dbhz = 50.0\n'
        )
        out = folder / f"out-{weighting}"
        process_file(conf, out)
        inn = np.genfromtxt(out / "innovations.csv", delimiter=",", names=True, dtype=None)
        pr = inn[(inn["kind"] == "gnss_pseudorange") & (inn["accepted"] == 1)]
        rms, z = position_per_axis(out, folder / "truth.csv")
        found[weighting] = (float(np.sqrt(np.mean(pr["normalized"] ** 2))), rms, z)
        print(weighting, found[weighting])
    nis_el, _, _ = found["elevation"]
    nis, rms, z = found["cn0"]
    # Thousands of innovations: the weighting's own test.
    assert abs(nis - 1.0) < 0.1 and nis_el > 1.15
    # One 400 s realization: its vertical error is one slow excursion (0.13 m at the start
    # against a 0.05 m sigma, falling to 0.06 m; the same by elevation on elevation noise,
    # rms(err/sd) 1.97 there), so the position is bounded at 2.5 sigma, the horizontal
    # held to the band.
    assert np.all(rms < [0.1, 0.1, 0.2]) and np.all(z < 2.5)
    assert 0.6 < z[0] < 1.4 and 0.6 < z[1] < 1.4


def test_a_tuned_config_written_elsewhere_keeps_its_raw_gnss_paths(flight: Path, tmp_path: Path):
    """The tuned TOML in another folder: [gnss_raw]'s rover and navigation files, and the
    [input] paths, relative to it; an empty [input] gnss stays empty."""
    from gnssins.tuning.tune import _rebase

    src = _config(flight, "tight")
    cfg = load_config(src)
    dst = tmp_path / "elsewhere" / "tuned.toml"
    dst.parent.mkdir()
    moved = _rebase(cfg, src, dst)
    assert moved.input is not None and moved.gnss_raw is not None
    assert moved.input.gnss == ""
    assert (dst.parent / moved.gnss_raw.rover).resolve() == (flight / "rover.obs").resolve()
    assert (dst.parent / moved.gnss_raw.nav[0]).resolve() == (flight / NAV.name).resolve()
    assert (dst.parent / moved.input.imu).resolve() == (flight / cfg.input.imu).resolve()


def test_the_broadcast_orbits_error_is_in_the_observations_and_their_truth() -> None:
    """SimConfig.raw_ephemeris_error_period_s: per satellite a sinusoid of that period
    along the range, of the sigma the filter weighs its system by (GLONASS 5 m, GPS 0), on
    the pseudorange exactly as rover_errors.csv gives it and its rate on the Doppler
    (against the same flight without it, whose other errors are the same), the same on the
    base station's codes (the satellites' error, which differencing cancels)."""
    glonass = NAV.parent / "SkydelRINEX_S_20238959_1800S_RN.rnx"
    flight = {
        "duration_s": 400.0,
        "rest_s": 60.0,
        "imu_rate_hz": 50.0,
        "gps_week": 2244,
        "start_tow_s": 36_600.0,
        "raw_nav": [str(NAV), str(glonass)],
        "raw_systems": "GR",
        # A base station: noise of its own, the same orbits.
        "raw_base_offset_m": (300.0, -200.0, 5.0),
        "seed": 5,
    }
    plain = simulate(SimConfig(**flight))
    period = 120.0
    sim = simulate(SimConfig(**flight, raw_ephemeris_error_period_s=period))
    with pytest.raises(InputError, match="raw_ephemeris_error_period_s: must be positive"):
        simulate(SimConfig(**flight, raw_ephemeris_error_period_s=0.0))
    assert sim.raw_errors is not None and plain.raw_errors is not None
    col = {n: k for k, n in enumerate(RAW_ERROR_HEADER.split(","))}
    e = sim.raw_errors
    eph, t, label = e[:, col["ephemeris_m"]], e[:, col["time_s"]], e[:, col["satellite"]]
    gps, glo = label // 256 == ord("G"), label // 256 == ord("R")
    assert gps.sum() > 10_000 and glo.sum() > 10_000
    assert np.all(eph[gps] == 0.0) and np.all(plain.raw_errors[:, col["ephemeris_m"]] == 0.0)
    # Per GLONASS satellite exactly a sinusoid of the period; its rate for the Doppler.
    w = 2.0 * np.pi / period
    rate = np.zeros_like(eph)
    for sat in np.unique(label[glo]):
        m = label == sat
        basis = np.column_stack([np.cos(w * t[m]), np.sin(w * t[m])])
        (a, b), *_ = np.linalg.lstsq(basis, eph[m], rcond=None)
        assert np.max(np.abs(basis @ [a, b] - eph[m])) < 1e-6
        rate[m] = w * (b * np.cos(w * t[m]) - a * np.sin(w * t[m]))
    rms = float(np.sqrt(np.mean(eph[glo] ** 2)))
    print(f"GLONASS broadcast error: RMS {rms:.2f} m over {np.unique(label[glo]).size} satellites")
    assert 0.65 < rms / 5.0 < 1.35
    keys = [(float(x) % 86_400.0, satellite_name(int(s))) for x, s in zip(t, label, strict=True)]
    a, b = _c1c(plain.raw_rinex or ""), _c1c(sim.raw_rinex or "")
    assert a.keys() == b.keys() and len(a) == len(e)
    assert max(abs(b[k] - a[k] - x) for k, x in zip(keys, eph, strict=True)) < 1.5e-3
    base_a, base_b = _c1c(plain.raw_base_rinex or ""), _c1c(sim.raw_base_rinex or "")
    both = [(k, x) for k, x in zip(keys, eph, strict=True) if k in base_a]
    assert len(both) > 0.9 * len(keys)
    assert max(abs(base_b[k] - base_a[k] - x) for k, x in both) < 1.5e-3
    # The Doppler (Hz, -rate / lambda) on each slot's own G1 carrier.
    header = (sim.raw_rinex or "").split("END OF HEADER")[0]
    slots = "".join(x[:60] for x in header.splitlines() if "GLONASS SLOT / FRQ #" in x)
    channel = {f"R{int(n):02d}": int(k) for n, k in re.findall(r"R(\d\d)\s+(-?\d+)", slots)}
    da, db = _c1c(plain.raw_rinex or "", 2), _c1c(sim.raw_rinex or "", 2)
    worst = 0.0
    for k, r in zip(keys, rate, strict=True):
        if k[1].startswith("R"):
            lam = 299_792_458.0 / (1602e6 + 0.5625e6 * channel[k[1]])
            worst = max(worst, abs(-(db[k] - da[k]) * lam - r))
    top = float(np.max(np.abs(rate)))
    print(f"the Doppler's rate off by at most {worst:.1e} m/s (the rate up to {top:.2f})")
    assert worst < 1e-3


#: The same Skydel run's GLONASS ephemerides beside NAV's GPS ones.
GLONASS_NAV = NAV.parent / "SkydelRINEX_S_20238959_1800S_RN.rnx"


def _glonass_flight(folder: Path, **settings: Any) -> Path:
    """400 s of GPS and GLONASS observations (``raw_systems = "GR"``, and ``settings``)
    written into ``folder`` with both navigation files."""
    cfg = SimConfig(
        duration_s=400.0,
        rest_s=60.0,
        imu_rate_hz=100.0,
        gps_week=2244,
        start_tow_s=36_600.0,
        raw_nav=[str(NAV), str(GLONASS_NAV)],
        raw_systems="GR",
        seed=5,
        **settings,
    )
    write_simulation(simulate(cfg), folder, imu_format="npz")
    for n in (NAV, GLONASS_NAV):
        shutil.copyfile(n, folder / n.name)
    return folder


def _glonass_config(folder: Path, lines: str = "", carrier: bool = False) -> Path:
    """The tight config (code only, or with the ``carrier``) of :func:`_glonass_flight`'s
    folder with both systems, ``lines`` added to its [gnss_raw]."""
    conf = _config(folder, "tight", carrier=carrier)
    conf.write_text(
        conf.read_text().replace(
            f'nav = ["{NAV.name}"]', f'nav = ["{NAV.name}", "{GLONASS_NAV.name}"]'
        )
        + 'systems = "GR"\n'
        + lines
    )
    return conf


def test_glonass_beside_gps_in_the_product(tmp_path: Path) -> None:
    """A flight's GPS and GLONASS observations (``raw_systems = "GR"``, the same Skydel
    run's GLONASS ephemerides beside the GPS ones) written as RINEX 3 with the slots'
    channels in the header, RTKLIB's single points of them, and the tight filter with
    both: every GLONASS satellite on its own carrier, its time's offset a state, the
    counts per constellation in summary.json."""
    folder = _glonass_flight(tmp_path / "data")
    header = (folder / "rover.obs").read_text(encoding="ascii").split("END OF HEADER")[0]
    assert "R    4 C1C L1C D1C S1C" in header and " 24 R01  1 R02 -4" in header
    conf = _glonass_config(folder)
    out = folder / "out"
    process_file(conf, out, reference=folder / "truth.csv")
    summary = json.loads((out / "summary.json").read_text())
    sats = summary["satellites"]
    print({k: v["gnss_pseudorange"] for k, v in sats.items()})
    assert set(sats) == {"G", "R"} and sats["R"]["satellites"] >= 7
    for kind in ("gnss_pseudorange", "gnss_range_rate"):
        assert sats["R"][kind]["used"] > 7 * 1000
        assert sats["R"][kind]["rejected"] < 0.001 * sats["R"][kind]["used"]
    assert "system_offset" in summary["states"]
    horizontal, velocity = _errors(out)
    print(f"GPS + GLONASS: horizontal {horizontal:.3f} m, velocity {velocity:.4f} m/s")
    assert horizontal < 0.06 and velocity < 0.005


def test_glonass_broadcast_errors_are_states_in_the_product(tmp_path: Path) -> None:
    """The GLONASS flight with the broadcast orbits' error simulated (5 m per satellite,
    slow as an orbit's): by default ([gnss_raw] broadcast_error_time_s = 3600) each
    satellite's error is a state over its message, and the sigmas cover the error; white
    (0), 7-8 satellites' pseudoranges average it down as it does not."""
    folder = _glonass_flight(tmp_path / "data", raw_ephemeris_error_period_s=40544.0)
    found = {}
    for time_s in ("3600.0", "0.0"):
        conf = _glonass_config(folder, f"broadcast_error_time_s = {time_s}\n")
        out = folder / f"out-{time_s}"
        process_file(conf, out)
        summary = json.loads((out / "summary.json").read_text())
        states = [s for s in summary["states"] if s.startswith("broadcast_error_")]
        rms, z = position_per_axis(out, folder / "truth.csv")
        found[time_s] = (states, rms, z)
        print(
            f"broadcast_error_time_s {time_s}: {len(states)} states, RMS {rms.round(3)} m, "
            f"rms(err/sd) {z.round(2)}"
        )
    (states, err, z), (white_states, err_white, z_white) = found["3600.0"], found["0.0"]
    # Measured: 7 states, RMS 0.031 / 0.025 / 0.047 m, rms(err/sd) 0.87 / 1.12 / 0.96;
    # white 0.332 / 0.021 / 0.722 m, 9.43 / 0.91 / 15.64.
    assert 6 <= len(states) <= 9 and not white_states
    assert np.all(z > 0.6) and np.all(z < 1.4)
    assert np.max(z_white) > 3.0
    assert np.linalg.norm(err) < 0.5 * np.linalg.norm(err_white)
    # Every IMU block and the carrier's copies leave room for 5 of the 7 at a time
    # (31 states of 36): the stretches without one stay white, and the run says so. (With
    # a lever-arm block the clock's first estimate had made every tight run panic.)
    conf = _glonass_config(folder, carrier=True)
    text = conf.read_text()
    full, n = re.subn(
        r"^states = \[[^\]]*\]",
        'states = ["accel_bias", "gyro_drift", "accel_scale", "gyro_scale", "lever_arm"]',
        text,
        flags=re.M,
    )
    assert n == 1
    conf.write_text(full)
    process_file(conf, folder / "out-full")
    summary = json.loads((folder / "out-full" / "summary.json").read_text())
    assert [s for s in summary["states"] if s.startswith("broadcast_error_")] == [
        f"broadcast_error_{k}" for k in range(1, 6)
    ]
    (note,) = [n for n in summary["input_notes"] if "broadcast error" in n]
    print(note)
    assert "weighed white: the states had room for 5 at a time" in note
