"""A VectorNav receiver's raw measurements (INSTINCT's CSV of the VN-310's RawMeas) as
RINEX 3: the fields, bands, flags and numbering on a hand-made file, refusals naming the
line; and the real static VN-310 record of ../shared/data/real/instinct-tckf tightly
coupled, against RTKLIB's single points on the same observations."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gnssins.errors import FileFormatError
from gnssins.gnss import vectornav
from gnssins.gnss.raw import is_rinex_obs, read_rinex_header
from gnssins.io.gnss import read_rtklib_pos

ROOT = Path(__file__).resolve().parents[1]
VN310 = ROOT.parent / "shared" / "data" / "real" / "instinct-tckf"
EXAMPLE = ROOT / "examples" / "vn310-static" / "process.toml"

HEADER = (
    "Time [s],GpsCycle,GpsWeek,GpsTow [s],GNSS1::RawMeas::Tow [s],GNSS1::RawMeas::Week,"
    "GNSS1::RawMeas::NumSats,GNSS1::RawMeas::Satellites"
)
FLAGS_LOCKED = "0|1|1|1|1|0|0|0|0"
FLAGS_SLIP_HALF = "0|1|1|1|1|1|0|1|0"
FLAGS_NO_PHASE = "0|1|1|1|0|0|0|0|0"


def group(sys_: int, sv: int, freq: int, chan: int, cno: int, flags: str, pr: float, mhz: float):
    """One signal whose carrier phase is its range in cycles (plus an ambiguity)."""
    cp = pr * mhz * 1e6 / 299_792_458.0 + 1234.0 if flags != FLAGS_NO_PHASE else 0.0
    return f"[{sys_}|{sv}|{freq}|{chan}|0|{cno}|{flags}|{pr:.3f}|{cp:.3f}|-1234.5]"


def write_csv(path: Path, epochs: list[tuple[float, list[str]]], repeat: int = 2) -> Path:
    lines = [HEADER]
    for tow, groups in epochs:
        # A logger writes a row per message: each measurement epoch on several rows.
        for k in range(repeat):
            stamp = f"{k * 0.1:.1f},2,2268,{tow + k * 0.1:.3f}"
            lines.append(f"{stamp},{tow:.3f},2268,{len(groups)},{''.join(groups)}")
    path.write_text("\n".join(lines) + "\n")
    return path


def epoch(tow: float, slip: bool = False) -> tuple[float, list[str]]:
    return tow, [
        group(0, 1, 1, 1, 41, FLAGS_LOCKED, 21_496_781.87, 1575.42),
        group(0, 1, 2, 11, 38, FLAGS_LOCKED, 21_496_767.10, 1227.60),
        # Galileo E5b recorded as frequency code 7 (as the VN-310 does), Q channel.
        group(2, 10, 7, 9, 44, FLAGS_SLIP_HALF if slip else FLAGS_LOCKED, 23_305_579.80, 1207.14),
        group(2, 10, 1, 1, 42, FLAGS_LOCKED, 23_305_596.41, 1575.42),
        # SBAS PRN 123: RINEX S23; code lock without a phase.
        group(1, 123, 1, 1, 38, FLAGS_NO_PHASE, 36_908_074.31, 1575.42),
        # A frequency code without a phase and not L1, L2 or L5: left out, and said.
        group(0, 5, 4, 1, 30, FLAGS_NO_PHASE, 23_000_000.0, 1278.75),
    ]


def test_raw_measurements_become_rinex_3_with_their_bands_flags_and_numbers(tmp_path):
    csv = write_csv(tmp_path / "gnss.csv", [epoch(385980.794), epoch(385980.994, slip=True)])
    assert vectornav.is_rawmeas_csv(csv) and not is_rinex_obs(csv)
    out = vectornav.write_rinex(csv, tmp_path / "rover.obs")
    assert is_rinex_obs(out)
    head = read_rinex_header(out)
    assert head.version == 3.04 and abs(head.interval_s - 0.2) < 1e-9
    text = out.read_text().splitlines()
    types = {ln[0]: ln[:60].split()[2:] for ln in text if ln[60:].strip() == "SYS / # / OBS TYPES"}
    assert types == {
        "E": ["C1C", "L1C", "D1C", "S1C", "C7Q", "L7Q", "D7Q", "S7Q"],
        "G": ["C1C", "L1C", "D1C", "S1C", "C2L", "L2L", "D2L", "S2L"],
        "S": ["C1C", "L1C", "D1C", "S1C"],
    }
    assert any(
        "left out: 2 signals of sys 0 code 4, band or channel unknown" in ln for ln in text[:10]
    )
    epochs = [i for i, ln in enumerate(text) if ln.startswith(">")]
    assert len(epochs) == 2 and text[epochs[0]].startswith("> 2023 06 29 11 13  0.7940000  0  3")
    sats = {ln[:3]: ln for ln in text[epochs[1] + 1 :]}
    assert set(sats) == {"E10", "G01", "S23"}

    def field(line: str, k: int) -> tuple[str, str]:
        f = line[3 + 16 * k : 3 + 16 * (k + 1)].ljust(16)
        return f[:14].strip(), f[14]

    # G01: C1C, L1C ... C2L; E10's E5b carrier flagged (slip and half cycle: LLI 3).
    assert field(sats["G01"], 0) == ("21496781.870", " ")
    assert field(sats["G01"], 4)[0] == "21496767.100"
    assert field(sats["E10"], 5)[1] == "3" and field(sats["E10"], 1)[1] == " "
    # SBAS without phase lock: no L, the code and the Doppler kept.
    assert field(sats["S23"], 1)[0] == "" and field(sats["S23"], 0)[0] == "36908074.310"
    assert field(sats["S23"], 2)[0] == "-1234.500"


def test_broken_raw_measurements_are_refused_naming_the_line(tmp_path):
    good = epoch(385980.794)[1]
    bad = write_csv(tmp_path / "short.csv", [(385980.794, [good[0], "[0|2|1|1|0|40|0|1]"])], 1)
    with pytest.raises(FileFormatError, match=r"short\.csv, line 2: .*2 fields|line 2: .*8 fields"):
        vectornav.write_rinex(bad, tmp_path / "o.obs")
    words = write_csv(tmp_path / "words.csv", [(385980.794, [good[0].replace("41", "x4")])], 1)
    with pytest.raises(FileFormatError, match=r"words\.csv, line 2: .*not a number"):
        vectornav.write_rinex(words, tmp_path / "o.obs")
    # A carrier of no system's band (a frequency code whose phase reads 1400 MHz).
    odd = write_csv(
        tmp_path / "odd.csv",
        [(385980.794, [group(0, 3, 4, 1, 40, FLAGS_LOCKED, 2.2e7, 1400.0)])],
        1,
    )
    with pytest.raises(FileFormatError, match=r"system G frequency code 4: a carrier of 1400\.0"):
        vectornav.write_rinex(odd, tmp_path / "o.obs")
    # A record cut short is the logger's last one, or damage.
    lines = write_csv(tmp_path / "cut.csv", [epoch(385980.794), epoch(385980.994)], 1)
    text = lines.read_text().splitlines()
    cut = tmp_path / "cut.csv"
    cut.write_text("\n".join([*text, text[1][:30]]) + "\n")
    assert vectornav.read_rawmeas(cut)[0][-1][1] == 385980.994
    cut.write_text("\n".join([text[0], text[1][:30], text[2]]) + "\n")
    with pytest.raises(FileFormatError, match=r"cut\.csv, line 2: 8 fields expected"):
        vectornav.write_rinex(cut, tmp_path / "o.obs")
    assert not (tmp_path / "o.obs").exists()


def scatter(
    lat_deg: np.ndarray, lon_deg: np.ndarray, h: np.ndarray
) -> tuple[float, float, np.ndarray]:
    """Horizontal and vertical scatter (m, RMS about the mean) and the mean (lat, lon, h)."""
    lat = np.radians(lat_deg)
    n = (lat - lat.mean()) * 6_371_000.0
    e = np.radians(lon_deg - lon_deg.mean()) * 6_371_000.0 * np.cos(lat.mean())
    mean = np.array([lat_deg.mean(), lon_deg.mean(), h.mean()])
    return float(np.sqrt(n.var() + e.var())), float(h.std()), mean


def process_example(example: Path, out: Path) -> dict:
    """`gnssins process EXAMPLE --out OUT` as a user runs it; its summary.json."""
    r = subprocess.run(
        [sys.executable, "-m", "gnssins", "process", str(example), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    return json.loads((out / "summary.json").read_text())


@pytest.mark.skipif(not VN310.is_dir(), reason="the shared real recordings are not here")
def test_the_real_vn310_at_rest_scatters_far_less_than_rtklib_single_points(tmp_path):
    """33 s at rest, 14-16 GPS and Galileo satellites at 5 Hz: the tightly coupled
    solution (forward and smoothed) against RTKLIB's single points of the same RINEX (the
    run's own gnss.pos: same mask, systems, ionosphere and troposphere)."""
    out = tmp_path / "out"
    s = process_example(EXAMPLE, out)
    m = s["measurements"]
    assert s["alignment"]["method"] == "static" and m["zupt"]["rejected"] == 0
    pr = m["gnss_pseudorange"]
    assert pr["used"] > 2000 and pr["rejected"] <= 0.02 * pr["used"]
    assert m["gnss_carrier_delta"]["used"] > 300
    spp = read_rtklib_pos(out / "gnss.pos")
    assert len(spp) == 166
    h_spp, v_spp, mean_spp = scatter(np.degrees(spp.lat_rad), np.degrees(spp.lon_rad), spp.height_m)
    results = {}
    for name in ("forward", "trajectory"):
        t = np.genfromtxt(out / f"{name}.csv", delimiter=",", names=True)
        results[name] = scatter(t["lat_deg"], t["lon_deg"], t["height_m"])
    # The codes' correlated error (range_error_sd_m, on by default) keeps the smoothed
    # sigma at what single points can know absolutely: RTKLIB's mean of the same codes
    # lies within three of it on each axis (without the block: 3-9 cm, 7-11 sigma off).
    sd = np.median([t["sd_north_m"], t["sd_east_m"], t["sd_down_m"]], axis=1)
    print(f"RTKLIB single: horizontal {h_spp:.3f} m, vertical {v_spp:.3f} m")
    for name, (h, v, mean) in results.items():
        gap = (mean - mean_spp) * [111_200.0, 111_200.0 * np.cos(np.radians(mean[0])), 1.0]
        print(f"{name}: horizontal {h:.4f} m, vertical {v:.4f} m; mean - RTKLIB's {gap.round(3)} m")
        assert h < 0.25 * h_spp and v < 0.25 * v_spp
        # Both are code solutions of the same observations: their means agree to a few
        # of the single points' scatter.
        assert np.linalg.norm(gap) < 2.0 * np.hypot(h_spp, v_spp)
        if name == "trajectory":
            print(f"smoothed sigma north / east / down {sd.round(3)} m")
            assert np.all(np.abs(gap * [1.0, 1.0, -1.0]) < 3.0 * sd) and np.all(sd < 1.5)


@pytest.mark.skipif(not VN310.is_dir(), reason="the shared real recordings are not here")
def test_a_real_receiver_s_glonass_satellites_aid_the_vn310_at_rest(tmp_path):
    """The same 33 s of the VN-310's IMU with the Reach M2's raw observations beside it
    (examples/vn310-reach-static: GPS, GLONASS, Galileo, BeiDou at 10 Hz): every
    constellation's pseudoranges used, GLONASS's each on its satellite's own carrier; the
    solution scatters far less than RTKLIB's single points of the same observations, and
    its mean lies within half their scatter of theirs (GLONASS's codes, metres off per
    satellite on this receiver, weighted as in single points: without their broadcast
    error term the two means were 1.23 m apart)."""
    out = tmp_path / "out"
    s = process_example(ROOT / "examples" / "vn310-reach-static" / "process.toml", out)
    sats = s["satellites"]
    print({k: (v["satellites"], v["gnss_pseudorange"]) for k, v in sats.items()})
    assert set(sats) == {"G", "R", "E", "C"}
    glonass = sats["R"]["gnss_pseudorange"]
    assert sats["R"]["satellites"] >= 6 and glonass["used"] > 2000
    assert glonass["rejected"] <= 0.02 * glonass["used"]
    spp = read_rtklib_pos(out / "gnss.pos")
    t = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    during = (spp.time_s >= t["time_s"][0]) & (spp.time_s <= t["time_s"][-1])
    h_spp, v_spp, mean_spp = scatter(
        np.degrees(spp.lat_rad[during]), np.degrees(spp.lon_rad[during]), spp.height_m[during]
    )
    h, v, mean = scatter(t["lat_deg"], t["lon_deg"], t["height_m"])
    gap = (mean - mean_spp) * [111_200.0, 111_200.0 * np.cos(np.radians(mean[0])), 1.0]
    print(
        f"RTKLIB single: horizontal {h_spp:.3f} m, vertical {v_spp:.3f} m; smoothed "
        f"{h:.4f} / {v:.4f} m, mean - RTKLIB's {gap.round(3)} m"
    )
    assert h < 0.25 * h_spp and v < 0.25 * v_spp
    assert np.linalg.norm(gap) < 0.5 * np.hypot(h_spp, v_spp)
