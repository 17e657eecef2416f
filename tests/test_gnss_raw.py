"""Raw GNSS through RTKLIB on its own public test data (../shared/data/real/rtklib-test:
two GSI receivers 3.3 km apart, RINEX 2.10, 2005-04-02, and a u-blox log; BSD-2), against
rnx2rtkp run here by hand with the options written out below; end to end with a static
IMU record at the rover; bad input."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gnssins.io.gnss import read_rtklib_pos
from gnssins.sim import SimConfig, simulate, write_simulation

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "rtklib-test"
ROVER, BASE, NAV = DATA / "07590920.05o", DATA / "30400920.05o", DATA / "07590920.05n"
UBX = DATA / "ubx_20080526.ubx"

pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason="the shared real recordings are not here")

# The options gnssins documents for its kinematic default on this 30 s GPS data.
BY_HAND = """\
pos1-posmode       =kinematic
pos1-soltype       =combined
pos1-frequency     =l1+2
pos1-ionoopt       =brdc
pos1-tropopt       =saas
pos1-elmask        =15
pos1-navsys        =45
pos2-armode        =fix-and-hold
out-solformat      =llh
out-outhead        =on
out-timesys        =gpst
out-outvel         =on
pos1-dynamics      =off
ant2-postype       =rinexhead
"""


def run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "gnssins", *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=cwd,
    )


def rows(pos):
    return np.array(
        [ln.split()[2:6] for ln in Path(pos).read_text().splitlines() if not ln.startswith("%")],
        dtype=float,
    )


@pytest.fixture(scope="module")
def kinematic(tmp_path_factory):
    d = tmp_path_factory.mktemp("rtk")
    r = run("gnss", str(ROVER), "--base", str(BASE), "--nav", str(NAV), "--out", str(d / "k.pos"))
    assert r.returncode == 0, r.stderr
    return d, r.stdout


def test_kinematic_equals_rnx2rtkp_by_hand(kinematic, tmp_path):
    d, out = kinematic
    assert shutil.which("rnx2rtkp"), "Debian's rtklib package is needed (.ci/run installs it)"
    (tmp_path / "hand.conf").write_text(BY_HAND)
    subprocess.run(
        ["rnx2rtkp", "-k", "hand.conf", "-o", "hand.pos", str(ROVER), str(BASE), str(NAV)],
        cwd=tmp_path,
        capture_output=True,
        check=True,
        timeout=300,
    )
    ours, hand = rows(d / "k.pos"), rows(tmp_path / "hand.pos")
    assert ours.shape == hand.shape and ours.shape[0] == 115
    np.testing.assert_array_equal(ours, hand)  # lat, lon, height, Q as written
    assert np.all(ours[:, 3] == 1)
    # The summary names what it found.
    assert "115 epochs" in out and "fix 100.0 %" in out and "ratio of fixed epochs" in out
    assert "35.132066140" in out  # the base position from its RINEX header
    # process reads it; the velocity columns are there, but without RTKLIB's dynamics
    # (off for 30 s data) they are zero with zero sigma, which the reader leaves out.
    g = read_rtklib_pos(d / "k.pos")
    assert len(g) == 115 and g.week == 1316 and g.vel_neu_mps is None
    assert "vn(m/s)" in (d / "k.pos").read_text()


def test_static_within_a_centimetre_of_the_kinematic_mean(kinematic, tmp_path):
    d, _ = kinematic
    r = run(
        "gnss",
        str(ROVER),
        "--base",
        str(BASE),
        "--mode",
        "static",
        "--out",
        str(tmp_path / "s.pos"),
    )
    assert r.returncode == 0, r.stderr
    k, s = read_rtklib_pos(d / "k.pos"), read_rtklib_pos(tmp_path / "s.pos")
    r_n = 6_384_000.0
    last = len(s) - 1  # the static solution of the whole session
    dn = (s.lat_rad[last] - k.lat_rad.mean()) * r_n
    de = (s.lon_rad[last] - k.lon_rad.mean()) * r_n * np.cos(k.lat_rad[0])
    du = s.height_m[last] - k.height_m.mean()
    assert np.sqrt(dn**2 + de**2 + du**2) < 0.01, (dn, de, du)


def test_ublox_log_converted_and_processed_single_point(tmp_path):
    r = run("gnss", str(UBX), "--mode", "single", "--out", str(tmp_path / "u.pos"))
    assert r.returncode == 0, r.stderr
    g = read_rtklib_pos(tmp_path / "u.pos")
    assert "single 100.0 %" in r.stdout and f"{len(g)} epochs" in r.stdout
    assert len(g) > 200 and "satellites min" in r.stdout
    assert np.all(g.quality == 5)


def _rawx_log(path: Path) -> None:
    """A u-blox log of ten RXM-RAWX epochs (written by pyubx2) with a dual-frequency
    receiver's signals: GPS L1 C/A, L2C and L5, Galileo E1 and E5b, BeiDou B1I and B2I,
    GLONASS G1 (the values are placeholders: only the signals matter here)."""
    from pyubx2 import GET, UBXMessage

    signals = [(0, 5, 0), (0, 5, 3), (0, 13, 6), (2, 11, 0), (2, 11, 5), (3, 20, 0), (3, 20, 2)]
    signals.append((6, 3, 0))
    out = bytearray()
    for k in range(10):
        kw: dict = dict(rcvTow=36600.0 + k, week=2244, leapS=18, numMeas=len(signals), version=1)
        for i, (gnss, sv, sig) in enumerate(signals, start=1):
            n = f"{i:02d}"
            kw |= {f"prMes_{n}": 2.2e7 + 1e3 * i, f"cpMes_{n}": 1.1e8 + 1e3 * i}
            kw |= {f"doMes_{n}": -500.0, f"gnssId_{n}": gnss, f"svId_{n}": sv, f"sigId_{n}": sig}
            kw |= {f"locktime_{n}": 5000, f"cno_{n}": 45, f"prValid_{n}": 1, f"cpValid_{n}": 1}
        out += UBXMessage("RXM", "RXM-RAWX", GET, **kw).serialize()
    path.write_bytes(bytes(out))


def test_signals_convbin_drops_from_a_ublox_log_are_named(tmp_path):
    """The signals of a log's RXM-RAWX messages against convbin's RINEX: those it left out
    in one note; none for the 2008 log (RXM-RAW, GPS L1 only)."""
    from gnssins.gnss.raw import _to_rinex, convbin_losses, ubx_signals

    log = tmp_path / "dual.ubx"
    _rawx_log(log)
    assert {(s, b) for s, b, _ in ubx_signals(log)} == {
        ("G", "1"),
        ("G", "2"),
        ("G", "5"),
        ("E", "1"),
        ("E", "7"),
        ("C", "2"),
        ("C", "7"),
        ("R", "1"),
    }
    obs, _ = _to_rinex(log, tmp_path, "dual")
    note = convbin_losses(log, obs)
    print(note)
    # Debian's convbin (2.4.3) keeps one signal per system of these: L1, E1, B1I, G1.
    assert note is not None and "\n" not in note and note.startswith("dual.ubx: convbin")
    for lost in ("G L2C", "G L5", "E E5b", "C B2I"):
        assert lost in note
    for kept in ("G L1", "E E1,", "C B1I", "R G1"):
        assert kept not in note
    old, _ = _to_rinex(UBX, tmp_path, "old")
    assert convbin_losses(UBX, old) is None


@pytest.mark.long(15)
def test_process_runs_rtklib_then_the_filter(tmp_path):
    # A static IMU record at the rover, at the test pair's time (GPS week 1316, from
    # 00:00:30 GPST), the antenna at the IMU centre; [gnss_raw] names the pair.
    k = tmp_path / "k.pos"
    assert run("gnss", str(ROVER), "--base", str(BASE), "--out", str(k)).returncode == 0
    ref = read_rtklib_pos(k)
    cfg = SimConfig(
        lat_deg=float(np.degrees(ref.lat_rad.mean())),
        lon_deg=float(np.degrees(ref.lon_rad.mean())),
        height_m=float(ref.height_m.mean()),
        gps_week=1316,
        start_tow_s=518430.0,
        imu_rate_hz=100.0,
        lever_arm_m=(0.0, 0.0, 0.0),
        rest_s=3000.0,
        duration_s=6600.0,
        window_end_s=3000.0,
    )
    write_simulation(simulate(cfg), tmp_path / "sim", imu_format="npz", truth_rate_hz=1.0)
    text = (tmp_path / "sim" / "process.toml").read_text().replace('gnss = "gnss.pos"\n', "")
    text += f'\n[gnss_raw]\nrover = "{ROVER}"\nbase = "{BASE}"\n'
    (tmp_path / "sim" / "raw.toml").write_text(text)
    out = tmp_path / "out"
    r = run("process", str(tmp_path / "sim" / "raw.toml"), "--out", str(out), "-q")
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["gnss_raw"]["epochs"] == 115 and summary["gnss_raw"]["shares"]["fix"] == 1.0
    np.testing.assert_array_equal(rows(out / "gnss.pos"), rows(k))
    traj = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    r_n = 6_384_000.0
    dn = (np.radians(traj[:, 1]) - ref.lat_rad.mean()) * r_n
    de = (np.radians(traj[:, 2]) - ref.lon_rad.mean()) * r_n * np.cos(ref.lat_rad[0])
    du = traj[:, 3] - ref.height_m.mean()
    sd = traj[:, 10:13]
    # On the RTKLIB coordinates within their sigma (the filter's, of a static mean).
    assert np.abs(dn).max() < 3 * sd[:, 0].max() + 0.002
    assert np.abs(de).max() < 3 * sd[:, 1].max() + 0.002
    assert np.abs(du).max() < 3 * sd[:, 2].max() + 0.004
    assert "GNSS from RTKLIB" in (out / "report.html").read_text()
    resolved = (out / "config.resolved.toml").read_text()
    assert "[gnss_raw]" in resolved and "gnssins-gnss-" not in resolved  # no temporary path
    # Again: the cached solution is reused (same files and options).
    r = run("process", str(tmp_path / "sim" / "raw.toml"), "--out", str(out))
    assert r.returncode == 0 and "cached gnss.pos reused" in r.stdout, r.stdout + r.stderr


def shifted_day(src: Path, dst: Path) -> None:
    """The base file with every epoch a day later: no epoch in common with the rover."""
    lines = src.read_text().splitlines(keepends=True)
    out = []
    for ln in lines:
        if ln.startswith(" 05  4  2 "):
            ln = " 05  4  3 " + ln[10:]
        out.append(ln.replace("  2005     4     2", "  2005     4     3"))
    dst.write_text("".join(out))


@pytest.mark.parametrize("case", ["no_common_epochs", "missing_nav", "no_base_position", "no_tool"])
def test_bad_input_is_one_line_and_exit_1(tmp_path, case):
    args = ["gnss", str(ROVER), "--base", str(BASE), "--out", str(tmp_path / "x.pos")]
    env_path = None
    if case == "no_common_epochs":
        shifted_day(BASE, tmp_path / "base.05o")
        args[3] = str(tmp_path / "base.05o")
        expect = "have no common epochs"
    elif case == "missing_nav":
        args += ["--nav", str(tmp_path / "nope.05n")]
        expect = "nope.05n: no such navigation file"
    elif case == "no_base_position":
        text = BASE.read_text().splitlines(keepends=True)
        (tmp_path / "base.05o").write_text("".join(x for x in text if "APPROX POSITION" not in x))
        args[3] = str(tmp_path / "base.05o")
        expect = "no APPROX POSITION XYZ in the RINEX header"
    else:
        env_path = str(tmp_path)  # nothing on PATH
        expect = "install Debian's rtklib package"
    env = None if env_path is None else {**os.environ, "PATH": env_path}
    r = subprocess.run(
        [sys.executable, "-m", "gnssins", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert r.returncode == 1, r.stderr
    assert expect in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "x.pos").exists()


def test_the_options_gnssins_writes():
    import datetime as dt

    from gnssins.gnss.raw import RawGnss, RinexHeader, options_text

    def header(interval):
        t = dt.datetime(2026, 1, 1)
        return RinexHeader(Path("r.obs"), 3.04, (1.0, 2.0, 3.0), t, t, interval)

    fast = options_text(RawGnss(rover=Path("r"), base=Path("b"), systems="GE"), header(0.2))
    assert fast["pos1-dynamics"] == "on" and fast["pos1-navsys"] == str(1 + 8)
    assert fast["pos2-armode"] == "fix-and-hold" and fast["pos1-soltype"] == "combined"
    slow = options_text(RawGnss(rover=Path("r"), base=Path("b")), header(30.0))
    assert slow["pos1-dynamics"] == "off"
    given = options_text(
        RawGnss(
            rover=Path("r"),
            base=Path("b"),
            base_position="48.2,16.37,220.5",
            options={"pos1-elmask": "10", "pos1-frequency": "l1"},
        ),
        header(1.0),
    )
    assert given["ant2-postype"] == "llh" and given["ant2-pos3"] == "220.5000"
    assert given["pos1-elmask"] == "10" and given["pos1-frequency"] == "l1"  # passed through
    single = options_text(RawGnss(rover=Path("r"), mode="single"), header(1.0))
    assert "ant2-postype" not in single and single["pos2-armode"] == "off"


def test_tune_reads_a_gnss_raw_config_through_rtklib(tmp_path):
    from gnssins.config import load_config
    from gnssins.errors import FileFormatError
    from gnssins.run.inputs import read_recording
    from gnssins.tuning.tune import _read

    # A static IMU record at the rover's time; the config names only it and [gnss_raw].
    write_simulation(
        simulate(
            SimConfig(
                gps_week=1316, start_tow_s=518430.0, rest_s=600.0, duration_s=1800.0,
                window_end_s=600.0, imu_rate_hz=50.0, lat_deg=35.16, lon_deg=139.61,
            )
        ),
        tmp_path,
        imu_format="text",
    )  # fmt: skip
    cfg_path = tmp_path / "raw.toml"
    cfg_path.write_text(
        f'[input]\nimu = "imu.txt"\n[gnss_raw]\nrover = "{ROVER}"\nbase = "{BASE}"\n'
    )
    cfg = load_config(cfg_path)
    rec = _read(cfg, cfg_path)
    assert len(rec.gnss) == 115 and rec.gnss.week == 1316
    with pytest.raises(FileFormatError, match=r"\[input\] gnss: not set"):
        read_recording(cfg, cfg_path)


def test_every_option_gnssins_writes_is_one_the_installed_rtklib_takes(tmp_path):
    """Each mode's options through Debian's rnx2rtkp: it says nothing of them (it prints
    "invalid option value NAME" for a value it does not take, and goes on with its
    default). gnssins refuses a run where it says so, in one line."""
    import datetime as dt

    from gnssins.errors import InputError
    from gnssins.gnss.raw import RawGnss, RinexHeader, options_text, rtklib_messages

    t = dt.datetime(2005, 4, 2)
    header = RinexHeader(ROVER, 2.10, (1.0, 2.0, 3.0), t, t, 30.0)
    for mode in ("kinematic", "static", "single"):
        base = None if mode == "single" else BASE
        opts = options_text(RawGnss(rover=ROVER, base=base, mode=mode), header)
        conf = tmp_path / f"{mode}.conf"
        conf.write_text("".join(f"{k:<18} ={v}\n" for k, v in opts.items()))
        files = [ROVER, NAV] if base is None else [ROVER, BASE, NAV]
        r = subprocess.run(
            ["rnx2rtkp", "-k", str(conf), "-o", str(tmp_path / f"{mode}.pos"), *map(str, files)],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0 and rtklib_messages(r.stderr) == [], (mode, r.stderr)
    said = "processing : 2005/04/02\r\rinvalid option value pos1-frequency (/tmp/x/g.conf:3)\n"
    assert rtklib_messages(said) == ["invalid option value pos1-frequency"]
    r = run(
        "gnss", str(ROVER), "--nav", str(NAV), "--mode", "single", "--out", str(tmp_path / "x.pos")
    )
    assert r.returncode == 0, r.stderr
    # A value RTKLIB does not take (the spelling gnssins wrote until 2026-12-20): refused
    # in one line, exit 1, no output.
    from gnssins.gnss.raw import run_rtklib

    with pytest.raises(InputError, match=r"^rnx2rtkp invalid option value pos1-frequency: "):
        run_rtklib(
            RawGnss(rover=ROVER, nav=[NAV], mode="single", options={"pos1-frequency": "l1+l2"}),
            tmp_path / "y.pos",
        )
    assert not (tmp_path / "y.pos").exists()


def test_single_point_models_the_ionosphere_and_troposphere(kinematic, tmp_path):
    """RTKLIB's defaults are no ionosphere and no troposphere model: this receiver's
    single-point mean was 13.6 m high and 1.0 m off horizontally against its RTK fix
    (measured 2026-12-20). With broadcast ionosphere and Saastamoinen, as gnssins
    writes: 0.26 m and 0.30 m."""
    d, _ = kinematic
    r = run(
        "gnss", str(ROVER), "--nav", str(NAV), "--mode", "single", "--out", str(tmp_path / "s.pos")
    )
    assert r.returncode == 0, r.stderr
    k, s = read_rtklib_pos(d / "k.pos"), read_rtklib_pos(tmp_path / "s.pos")
    r_e = 6_384_000.0
    dn = (s.lat_rad.mean() - k.lat_rad.mean()) * r_e
    de = (s.lon_rad.mean() - k.lon_rad.mean()) * r_e * np.cos(k.lat_rad[0])
    du = s.height_m.mean() - k.height_m.mean()
    print(f"single-point mean minus RTK: north {dn:.2f}, east {de:.2f}, up {du:.2f} m")
    assert np.hypot(dn, de) < 0.7 and abs(du) < 1.5


@pytest.mark.parametrize(
    ("old", "new"), [(" 05  4  2", " 05 13  2"), (" 05  4  2  0  0", " 05  4  2  0 61")]
)
def test_a_rinex_epoch_that_does_not_exist_names_its_line(tmp_path, old, new):
    from gnssins.errors import FileFormatError
    from gnssins.gnss.raw import read_rinex_header

    lines = ROVER.read_text().splitlines(keepends=True)
    k = next(i for i, x in enumerate(lines) if x.startswith(old))
    lines[k] = new + lines[k][len(new) :]
    bad = tmp_path / "bad.05o"
    bad.write_text("".join(lines))
    with pytest.raises(FileFormatError, match=rf"bad\.05o, line {k + 1}: epoch .*no such time"):
        read_rinex_header(bad)
