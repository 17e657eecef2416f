"""Readers and writers: round trips, the real RTKLIB file, and bad input for every reader."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from gnssins import FileFormatError
from gnssins.io.gnss import (
    GnssPositions,
    datetime_to_gps,
    gps_to_datetime,
    read_kfgins_gnss,
    read_rtklib_pos,
    select_quality,
    write_kfgins_gnss,
    write_rtklib_pos,
)
from gnssins.io.imu import (
    NPZ_FORMAT,
    read_imu,
    read_kfgins_imu,
    read_npz_imu,
    write_kfgins_imu,
    write_npz_imu,
)
from gnssins.io.trajectory import Trajectory, read_trajectory_csv, write_trajectory_csv
from gnssins.run.inputs import gnss_velocity_from
from gnssins.run.process import gnss_array
from gnssins.units import DEG

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"


def imu_array(n=50):
    rng = np.random.default_rng(0)
    a = rng.normal(size=(n, 7)) * 1e-5
    a[:, 0] = 345600.0 + np.arange(n) * 0.005
    a[:, 6] -= 9.81 * 0.005  # at rest, level: gravity on the down axis
    return a


def gnss_positions(n=20):
    t = 345600.2 + 0.2 * np.arange(n)
    return GnssPositions(
        time_s=t,
        lat_rad=np.full(n, 48.2 * DEG) + 1e-7 * np.arange(n),
        lon_rad=np.full(n, 16.37 * DEG),
        height_m=np.linspace(180, 200, n),
        sd_neu_m=np.tile([0.02, 0.02, 0.04], (n, 1)),
        week=2400,
    )


def test_kfgins_imu_round_trip(tmp_path):
    a = imu_array()
    write_kfgins_imu(tmp_path / "imu.txt", a)
    b = read_kfgins_imu(tmp_path / "imu.txt")
    assert np.allclose(a[:, 0], b[:, 0], atol=1e-6) and np.allclose(a[:, 1:], b[:, 1:], rtol=1e-14)


def test_npz_imu_round_trip_is_exact(tmp_path):
    a = imu_array()
    write_npz_imu(tmp_path / "imu.npz", a)
    assert np.array_equal(read_npz_imu(tmp_path / "imu.npz"), a)
    assert np.array_equal(read_imu(tmp_path / "imu.npz"), a)


def test_npz_imu_core_and_python_paths_agree_and_check_alike(tmp_path):
    """Stored members (as ``np.savez`` writes them) are read by the core, compressed or
    float32 ones piecewise in Python: the same record, and the same refusals — a
    non-finite value and a time that does not increase by sample, a flipped byte by the
    zip CRC-32."""
    a = imu_array()
    n = a.shape[0]
    members = {"time_s": a[:, 0], "dtheta_rad": a[:, 1:4], "dv_mps": a[:, 4:7]}

    def save(name, compressed=False, **change):
        arrays = {**members, **change}
        p = tmp_path / name
        (np.savez_compressed if compressed else np.savez)(p, format=NPZ_FORMAT, **arrays)
        return p

    stored, packed = save("s.npz"), save("c.npz", compressed=True)
    assert np.array_equal(read_npz_imu(stored), a)
    assert np.array_equal(read_npz_imu(packed), a)
    # Column-major and integer members (np.save keeps a Fortran-ordered array so).
    fortran = read_npz_imu(save("o.npz", dtheta_rad=np.asfortranarray(a[:, 1:4])))
    assert np.array_equal(fortran, a)
    ints = np.arange(3 * n).reshape(n, 3)
    assert np.array_equal(read_npz_imu(save("i.npz", dv_mps=ints))[:, 4:7], ints)
    single = {k: members[k].astype(np.float32) for k in ("dtheta_rad", "dv_mps")}
    f32 = read_npz_imu(save("f.npz", **single))
    assert np.array_equal(f32[:, 0], a[:, 0])
    assert np.array_equal(f32[:, 1:], a[:, 1:].astype(np.float32).astype(float))
    nan = a[:, 4:7].copy()
    nan[n // 2, 1] = np.nan
    back = a[:, 0].copy()
    back[7] = back[6]
    for compressed in (False, True):
        with pytest.raises(FileFormatError, match=f"non-finite value in sample {n // 2}"):
            read_npz_imu(save("n.npz", compressed, dv_mps=nan))
        with pytest.raises(FileFormatError, match="time does not increase at sample 7"):
            read_npz_imu(save("b.npz", compressed, time_s=back))
    # A record long enough that the members are not read ahead whole by zipfile: the
    # flipped byte is found by the core's CRC-32.
    big = np.tile(a, (200, 1))
    big[:, 0] = np.arange(big.shape[0]) * 0.01
    write_npz_imu(stored, big)
    assert np.array_equal(read_npz_imu(stored), big)
    raw = bytearray(stored.read_bytes())
    at = raw.rindex(big[big.shape[0] // 3, 5].tobytes())
    raw[at] ^= 0x01
    flipped = tmp_path / "flipped.npz"
    flipped.write_bytes(bytes(raw))
    with pytest.raises(FileFormatError, match=r"bad CRC-32 of dv_mps\.npy"):
        read_npz_imu(flipped)


@pytest.mark.parametrize(
    ("text", "message", "line"),
    [
        # Damage in the middle (a partial first or last line is left out).
        ("1 2 3 4 5 6 7\n2 2 3 4 5 6\n3 2 3 4 5 6 7\n", "expected 7 fields", 2),
        ("1 2 3 4 5 6 7\n2 2 3 x 5 6 7\n3 2 3 4 5 6 7\n", "not a number", 2),
        ("# head\n1 2 3 4 5 6 7\n1 2 3 4 5 6 7\n", "time does not increase", 3),
        ("1 2 3 4 5 6 7\n2 2 3 nan 5 6 7\n3 2 3 4 5 6 7\n", "non-finite", 2),
    ],
)
def test_kfgins_imu_bad_lines_are_named(tmp_path, text, message, line):
    p = tmp_path / "imu.txt"
    p.write_text(text)
    with pytest.raises(FileFormatError, match=message) as e:
        read_kfgins_imu(p)
    assert e.value.line == line and f"line {line}" in str(e.value)


def test_imu_readers_refuse_missing_and_foreign_files(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        read_imu(tmp_path / "nope.txt")
    bad = tmp_path / "x.npz"
    with zipfile.ZipFile(bad, "w") as z:
        z.writestr("hello.txt", "hi")
    with pytest.raises(FileFormatError, match="gnssins-imu-1"):
        read_imu(bad)
    one = tmp_path / "one.txt"
    one.write_text("1 2 3 4 5 6 7\n")
    with pytest.raises(FileFormatError, match="at least 2"):
        read_imu(one)


def test_rtklib_pos_round_trip(tmp_path):
    g = gnss_positions()
    write_rtklib_pos(tmp_path / "g.pos", g, week=2400)
    r = read_rtklib_pos(tmp_path / "g.pos")
    assert r.week == 2400
    assert np.allclose(r.time_s, g.time_s, atol=1e-6)
    assert np.allclose(r.lat_rad, g.lat_rad, atol=1e-9 * DEG)
    assert np.allclose(r.height_m, g.height_m, atol=1e-4)
    assert np.allclose(r.sd_neu_m, g.sd_neu_m)


def test_rtklib_week_tow_and_utc_time_stamps(tmp_path):
    head = "%  {}   latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)   sdu(m)\n"
    p = tmp_path / "wt.pos"
    p.write_text(head.format("GPST") + "2400 345600.200 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n")
    r = read_rtklib_pos(p)
    assert r.week == 2400 and r.time_s[0] == pytest.approx(345600.2)
    utc = tmp_path / "utc.pos"
    utc.write_text(
        head.format("UTC") + "2026/01/07 23:59:42.200 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n"
    )
    r = read_rtklib_pos(utc)
    # 18 leap seconds: 23:59:42 UTC is 00:00:00 GPST on Thursday of week 2400.
    assert r.week == 2400 and r.time_s[0] == pytest.approx(345600.2)


FULL_HEAD = (
    "%  GPST            latitude(deg) longitude(deg) height(m) Q ns sdn(m) sde(m) sdu(m) "
    "sdne(m) sdeu(m) sdun(m) age(s) ratio vn(m/s) ve(m/s) vu(m/s) sdvn sdve sdvu\n"
)


def test_rtklib_correlations_velocity_and_quality(tmp_path):
    p = tmp_path / "full.pos"
    p.write_text(
        FULL_HEAD
        + "2025/07/08 19:34:18.499 40.1 -105.1 1601.0 1 21 0.02 0.03 0.04 0.01 -0.02 0.005 "
        "0.0 0.0 1.5 -0.5 0.25 0.05 0.06 0.07\n"
        + "2025/07/08 19:34:18.749 40.1 -105.1 1601.0 5 21 1.2 1.3 2.0 0.0 0.0 0.0 "
        "0.0 0.0 1.5 -0.5 0.25 0.05 0.06 0.07\n"
    )
    g = read_rtklib_pos(p)
    assert g.quality.tolist() == [1, 5]
    # Signed square roots of the covariances.
    np.testing.assert_allclose(g.cov_neu_m2[0], [1e-4, -4e-4, 2.5e-5])
    np.testing.assert_allclose(g.vel_neu_mps[0], [1.5, -0.5, 0.25])
    np.testing.assert_allclose(g.vel_sd_neu_mps[1], [0.05, 0.06, 0.07])
    fixed = select_quality(g, 2, p)
    assert len(fixed) == 1 and fixed.cov_neu_m2.shape == (1, 3)
    with pytest.raises(
        FileFormatError, match=r"no epoch with Q <= 1 \(fix or better\); found Q=5 \(single\)"
    ):
        select_quality(g.subset(g.quality == 5), 1, p)
    # The core's layout: covariances turned into north-east-down.
    a = gnss_array(g)
    np.testing.assert_allclose(a[0, 7:10], [1e-4, 4e-4, -2.5e-5])
    v = gnss_velocity_from(g)
    np.testing.assert_allclose(v[0, 1:4], [1.5, -0.5, -0.25])


def test_gps_time_conversions():
    t = gps_to_datetime(2400, 345600.25)
    assert (t.year, t.month, t.day, t.hour, t.microsecond) == (2026, 1, 8, 0, 250000)
    assert datetime_to_gps(t) == (2400, pytest.approx(345600.25))


def test_real_rtklib_file_reads():
    p = REAL / "rtklibexplorer-drive0708" / "gnss_1934_sf.pos"
    if not p.is_file():
        pytest.skip("shared real data not present")
    r = read_rtklib_pos(p)
    assert len(r) > 2000
    assert np.all(np.abs(r.lat_rad / DEG - 40.1) < 0.1)
    assert np.all(np.abs(r.lon_rad / DEG + 105.15) < 0.1)
    assert np.all(np.diff(r.time_s) > 0)
    # 4 Hz solution.
    assert np.median(np.diff(r.time_s)) == pytest.approx(0.25, abs=1e-3)
    assert r.quality is not None and np.mean(r.quality == 1) > 0.9


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("2026/01/08 00:00:00.200 48.2 16.37 180.0 1 9 0.01 0.01\n", "missing sdn"),
        ("2026/01/08 00:00:00.200 48.2 16.37 180.0 1 9 0.01 0.0 0.02\n", "positive"),
        ("2026/13/08 00:00:00.200 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n", "bad time stamp"),
        ("2026/01/08 00:00:00.200 48.2 abc 180.0 1 9 0.01 0.01 0.02\n", "not a number"),
        ("2026/01/08 00:00:00.200 48.2\n", "expected at least"),
        ("2026/01/08 00:00:00.200 98.2 16.37 180.0 1 9 0.01 0.01 0.02\n", "out of range"),
        (
            "2026/01/08 00:00:00.200 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n"
            "2026/01/08 00:00:00.200 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n",
            "does not increase",
        ),
        ("", "no solution epochs"),
        (
            "2026/01/08 00:00:00.200 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n"
            "2026/01/08 00:00:00.400 48.2 16.37 180.0 1 9 0.01\n"
            "2026/01/08 00:00:00.600 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n",
            "line 3: missing sdn/sde/sdu values",
        ),
    ],
)
def test_rtklib_bad_input(tmp_path, body, message):
    p = tmp_path / "bad.pos"
    p.write_text(
        "%  GPST latitude(deg) longitude(deg) height(m) Q ns sdn(m) sde(m) sdu(m)\n" + body
    )
    with pytest.raises(FileFormatError, match=message):
        read_rtklib_pos(p)


def test_kfgins_gnss_round_trip_and_bad_input(tmp_path):
    g = gnss_positions()
    write_kfgins_gnss(tmp_path / "g.txt", g)
    r = read_kfgins_gnss(tmp_path / "g.txt")
    assert np.allclose(r.lat_rad, g.lat_rad, atol=1e-11 * DEG)
    assert np.allclose(r.sd_neu_m, g.sd_neu_m)
    bad = tmp_path / "bad.txt"
    bad.write_text("1 48 16 100 0.1 0.1 0.1\n2 48 16 100 0.1 -0.1 0.1\n")
    with pytest.raises(FileFormatError, match=r"line 2.*positive"):
        read_kfgins_gnss(bad)
    bad.write_text("1 48 16 100 0.1 0.1\n")
    with pytest.raises(FileFormatError, match="expected 7 fields"):
        read_kfgins_gnss(bad)


def test_trajectory_csv_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    n = 30
    s = np.column_stack(
        [
            345600 + 0.01 * np.arange(n),
            rng.uniform(0.5, 0.9, n),
            rng.uniform(0.1, 0.3, n),
            rng.uniform(100, 500, n),
            rng.normal(size=(n, 3)),
            rng.uniform(-0.5, 0.5, (n, 2)),
            rng.uniform(0, 6.28, n),
        ]
    )
    sd = np.abs(rng.normal(size=(n, 9))) * 1e-2
    write_trajectory_csv(tmp_path / "t.csv", Trajectory(state=s, sd=sd))
    r = read_trajectory_csv(tmp_path / "t.csv")
    assert np.allclose(r.state[:, 1:3], s[:, 1:3], atol=1e-11 * DEG)
    assert np.allclose(r.state[:, 7:], s[:, 7:], atol=1e-9 * DEG)
    assert r.sd is not None and np.allclose(r.sd[:, :6], sd[:, :6], atol=1e-5)
    header = (tmp_path / "t.csv").read_text().splitlines()[0]
    assert header.startswith("time_s,lat_deg,lon_deg,height_m,vn_mps,ve_mps,vd_mps,roll_deg")


def test_trajectory_csv_bad_input(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("time_s,lat_deg\n1,2\n")
    with pytest.raises(FileFormatError, match="header lacks"):
        read_trajectory_csv(p)
    cols = "time_s,lat_deg,lon_deg,height_m,vn_mps,ve_mps,vd_mps,roll_deg,pitch_deg,heading_deg"
    p.write_text(cols + "\n1,48,16,100,0,0,0,0,0,0\n2,48,16,100,0,0,0,0,zero,0\n")
    with pytest.raises(FileFormatError, match="line 3: not a number"):
        read_trajectory_csv(p)


def test_generic_gnss_text(tmp_path):
    from gnssins.io.gnss import GnssTextLayout, read_text_gnss

    g = gnss_positions()
    # Time in ms, longitude before latitude, sigmas last.
    rows = np.column_stack(
        [g.time_s * 1e3, g.lon_rad / DEG, g.lat_rad / DEG, g.height_m, g.sd_neu_m]
    )
    p = tmp_path / "g.csv"
    p.write_text(
        "t_ms;lon;lat;h;sn;se;su\n" + "\n".join(";".join(f"{v:.17g}" for v in r) for r in rows)
    )
    layout = GnssTextLayout(
        time_column=1,
        lon_column=2,
        lat_column=3,
        height_column=4,
        sd_columns=(5, 6, 7),
        delimiter=";",
        skip_lines=1,
        time_scale=1e-3,
    )
    r = read_text_gnss(p, layout)
    np.testing.assert_allclose(r.time_s, g.time_s, rtol=1e-15)
    np.testing.assert_allclose(r.lat_rad, g.lat_rad, rtol=1e-15)
    np.testing.assert_allclose(r.lon_rad, g.lon_rad, rtol=1e-15)
    np.testing.assert_array_equal(r.sd_neu_m, g.sd_neu_m)
    # Without sigma columns: the constant.
    r = read_text_gnss(p, GnssTextLayout(**{**layout.__dict__, "sd_columns": None}))
    assert np.all(r.sd_neu_m == [0.02, 0.02, 0.05])
    with pytest.raises(FileFormatError, match=r"uses columns .* but the file has 7"):
        read_text_gnss(p, GnssTextLayout(**{**layout.__dict__, "sd_columns": (5, 6, 9)}))


@pytest.mark.parametrize(
    "source", ["simulated", "utc", "week_tow", "fractions", "real_car", "rtklib_velocities"]
)
def test_rtklib_pos_read_at_once_equals_line_by_line(tmp_path, monkeypatch, source):
    import dataclasses
    from pathlib import Path

    import gnssins.io.gnss as gnss_io

    real = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
    cols = "latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)   sdu(m)\n"
    head = "%  {}                  " + cols
    p = tmp_path / "x.pos"
    if source == "simulated":
        from gnssins.sim import SimConfig, simulate

        g = simulate(SimConfig(duration_s=600.0, rest_s=60.0, imu_rate_hz=100.0)).gnss
        write_rtklib_pos(p, g, week=2400)
    elif source == "utc":
        p.write_text(
            head.format("UTC")
            + "2016/12/31 23:59:59.800 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n"
            + "2017/01/01 00:00:00.200 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n"
        )
    elif source == "week_tow":
        p.write_text(
            "%  GPST          "
            + cols
            + "2400 604799.800 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n"
            + "2401 0.200 48.2 16.37 180.0 2 9 0.01 0.01 0.02\n"
        )
    elif source == "fractions":
        # Microseconds; one and two digit months and days; a leap day.
        p.write_text(
            head.format("GPST")
            + "2024/2/29 23:59:59.999999 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n"
            + "2024/03/1 00:00:00.000001 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n"
            + "2024/03/01 00:00:00.5 48.2 16.37 180.0 1 9 0.01 0.01 0.02\n"
        )
    elif source == "real_car":
        p = real / "rtklibexplorer-drive0708" / "gnss_1934_sf.pos"
        if not p.is_file():
            pytest.skip("the shared real recordings are not here")
    else:
        rtk = real / "rtklib-test"
        if not rtk.is_dir():
            pytest.skip("the shared real recordings are not here")
        import subprocess
        import sys

        subprocess.run(
            [sys.executable, "-m", "gnssins", "gnss", str(rtk / "07590920.05o"), "--base",
             str(rtk / "30400920.05o"), "--out", str(p), "-q"],
            check=True, timeout=300,
        )  # fmt: skip
    fast = read_rtklib_pos(p)
    monkeypatch.setattr(gnss_io, "_pos_rows_at_once", lambda *a: None)
    slow = read_rtklib_pos(p)
    for f in dataclasses.fields(fast):
        a, b = getattr(fast, f.name), getattr(slow, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            assert a == b, f.name


def test_innovation_tables_are_written_as_python_formats_them(tmp_path):
    """The core's `%.6g` and label columns give the bytes of Python's own formatting (the
    innovation writer was an f-string loop), over magnitudes from 1e-300 to 1e300, both
    signs, zeros of both signs, ties of the rounding and whole numbers; a line per
    component present (its sd positive), the satellite by name."""
    from gnssins.run.measurements import MEASUREMENT_KINDS
    from gnssins.run.process import INNOVATION_HEADER, _write_innovations

    rng = np.random.default_rng(3)
    n = 20000
    rows = np.zeros((n, 15))
    rows[:, 0] = 345600.0 + np.sort(rng.uniform(0, 7200, n))
    rows[:, 1] = rng.integers(0, len(MEASUREMENT_KINDS), n)
    mags = 10.0 ** rng.uniform(-300, 300, (n, 3))
    rows[:, 2:5] = mags * rng.choice([-1.0, 1.0], (n, 3))
    nu = rows[:, 2:5]
    whole = rng.random((n, 3)) < 0.1
    nu[whole] = np.round(rng.normal(0.0, 1000.0, int(whole.sum())))
    special = [0.0, -0.0, 0.5, 2.5, 9.9999996, 999999.5, 123456.5, 1e-5, 0.0001, 1e16, 7.0]
    rows[: len(special), 2] = special
    # Components present: one, two or three (the rest sd 0), or none at all.
    count = rng.integers(0, 4, n)
    rows[:, 5:8] = 10.0 ** rng.uniform(-300, 300, (n, 3)) * (np.arange(3) < count[:, None])
    rows[:, 8] = rng.exponential(1.0, n)
    rows[:, 9] = rng.integers(0, 2, n)
    rows[:, 10] = rng.integers(0, 2, n)
    sats = rng.random(n) < 0.3
    rows[sats, 12] = ord("G") * 256 + rng.integers(1, 33, int(sats.sum()))
    path = tmp_path / "inn.csv"
    _write_innovations(path, rows)
    lines = [INNOVATION_HEADER]
    for r in rows:
        sat = f"G{int(r[12]) % 256:02d}" if r[12] else ""
        for k in [k for k in range(3) if r[5 + k] > 0] or [0]:
            lines.append(
                f"{r[0]:.6f},{MEASUREMENT_KINDS[int(r[1])]},{sat},{r[2 + k]:.6g},"
                f"{r[5 + k]:.6g},{r[8]:.4f},{int(r[9])},{int(r[10])},{k + 1}"
            )
    assert path.read_text() == "\n".join(lines) + "\n"
    empty = tmp_path / "empty.csv"
    _write_innovations(empty, np.zeros((0, 15)))
    assert empty.read_text() == lines[0] + "\n"
