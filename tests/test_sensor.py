"""Products at a sensor against the simulator's exact truth, carried to the sensor here with
the test's own geometry (ECEF through pyproj, rotation matrices written out below) — no
code shared with gnssins.products.sensor / gnssins.products.mapframe.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pyproj import Proj, Transformer

from gnssins.config import SensorSection
from gnssins.errors import InputError
from gnssins.io.events import Events
from gnssins.io.sbet import read_sbet_records, read_smrmsg_records
from gnssins.io.trajectory import Trajectory
from gnssins.products.export import FILE_NAMES, sensor_table
from gnssins.products.mapframe import MapFrame
from gnssins.products.sensor import interpolate
from gnssins.sim import SimConfig, simulate, write_simulation

D = np.pi / 180
MGON = np.pi / 200_000
LEVER = np.array([0.52, -0.21, 0.33])
BORESIGHT = (1.1, -1.7, 88.0)
GEOCENTRIC = Transformer.from_crs(4979, 4978, always_xy=True)


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def c_nb(roll, pitch, heading):
    return rz(heading) @ ry(pitch) @ rx(roll)


def c_en(lat, lon):
    """NED axes in ECEF (columns north, east, down)."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-sl * co, -so, -cl * co], [-sl * so, co, -cl * so], [cl, 0.0, -sl]])


# Camera axes in the sensor frame, from DESIGN.md's words.
PHOTOGRAMMETRIC = np.column_stack([[0, 1, 0], [1, 0, 0], [0, 0, -1]]).astype(float)
OPENCV = np.column_stack([[0, 1, 0], [-1, 0, 0], [0, 0, 1]]).astype(float)
ENU_NED = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])


def sensor_truth(state, lever=LEVER, boresight=BORESIGHT):
    """ECEF position and sensor-to-ECEF rotation of the sensor at truth states."""
    r_bs = c_nb(*(np.array(boresight) * D))
    pos, rot = [], []
    for s in state:
        x = np.array(GEOCENTRIC.transform(s[2] / D, s[1] / D, s[3]))
        cen, cnb = c_en(s[1], s[2]), c_nb(*s[7:10])
        pos.append(x + cen @ cnb @ lever)
        rot.append(cen @ cnb @ r_bs)
    return np.array(pos), np.array(rot)


def geodetic(x_e):
    lon, lat, h = GEOCENTRIC.transform(x_e[:, 0], x_e[:, 1], x_e[:, 2], direction="INVERSE")
    return np.column_stack([lat, lon, h])  # deg, deg, m


def in_turns(sim, k=400, seed=2):
    """Random times in the 25-degree bank turns of a simulated flight (|roll| > 20 deg)."""
    s = sim.truth.state
    turning = s[np.abs(s[:, 7]) > 20 * D, 0]
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(turning[1:-1], k, replace=False) + rng.uniform(0, 0.005, k))


def test_interpolation_error_in_bank_turns_is_below_the_bound():
    # Events at random times in the turns; the exact truth there from the simulator,
    # the interpolation from its 200 Hz truth.
    cfg = SimConfig(duration_s=600.0, rest_s=60.0, line_s=60.0, imu_rate_hz=200.0)
    cfg.sensor_errors = False
    sim0 = simulate(cfg)
    cfg.event_times_s = in_turns(sim0).tolist()
    sim = simulate(cfg)
    ev = sim.events.state
    assert len(ev) == 400 and np.abs(ev[:, 7]).min() > 19 * D
    got = interpolate(sim.truth, ev[:, 0]).state
    x_true = np.array([GEOCENTRIC.transform(s[2] / D, s[1] / D, s[3]) for s in ev])
    x_got = np.array([GEOCENTRIC.transform(s[2] / D, s[1] / D, s[3]) for s in got])
    pos_err = np.linalg.norm(x_got - x_true, axis=1)
    att_err = [
        np.arccos(np.clip((np.trace(c_nb(*a[7:10]).T @ c_nb(*b[7:10])) - 1) / 2, -1, 1))
        for a, b in zip(ev, got, strict=True)
    ]
    assert pos_err.max() < 1e-4  # 0.1 mm
    assert max(att_err) < 0.01 * MGON


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A 900 s flight at 200 Hz with a camera firing at 1 Hz and a 30 s GNSS outage,
    processed with a camera and a scanner in the config."""
    d = tmp_path_factory.mktemp("flight")
    cfg = SimConfig(duration_s=900.0, rest_s=100.0, imu_rate_hz=200.0, events_hz=1.0, seed=4)
    cfg.outages_s = [(400.0, 430.0)]
    sim = simulate(cfg)
    write_simulation(sim, d, imu_format="npz", truth_rate_hz=10.0)
    with open(d / "process.toml", "a", encoding="utf-8") as f:
        f.write(
            f"""
[[sensor]]
name = "cam"
kind = "camera"
lever_arm_m = {LEVER.tolist()}
boresight_deg = {list(BORESIGHT)}

[[sensor]]
name = "lidar"
kind = "scanner"
lever_arm_m = {LEVER.tolist()}
boresight_deg = {list(BORESIGHT)}

[export]
crs = "EPSG:32633"
formats = ["csv", "metashape", "pix4d"]
"""
        )
    out = d / "out"
    r = run("process", str(d / "process.toml"), "--out", str(out), "-q")
    assert r.returncode in (0, 3), r.stderr
    return sim, d, out


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "gnssins", *args], capture_output=True, text=True, timeout=300
    )


def read_csv(path):
    lines = Path(path).read_text().splitlines()
    assert lines[0].startswith("#") and "EPSG:32633" in lines[0]
    cols = lines[1].split(",")
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[2:]])
    return {c: rows[:, i] for i, c in enumerate(cols)}


def convergence(lat_deg, lon_deg, crs="EPSG:32633"):
    f = Proj(crs).get_factors(lon_deg, lat_deg)
    # pyproj's meridian convergence is the true azimuth of grid north.
    return -np.asarray(f.meridian_convergence) * D


def expected_opk(rot_e, lat_deg, lon_deg, axes):
    """Omega, phi, kappa of the exact truth: camera -> ECEF -> local ENU -> grid."""
    out = []
    gam = convergence(lat_deg, lon_deg)
    for r, la, lo, g in zip(rot_e, lat_deg, lon_deg, gam, strict=True):
        r_map = rz(-g) @ ENU_NED @ c_en(la * D, lo * D).T @ r @ axes
        out.append(
            [
                np.arctan2(-r_map[1, 2], r_map[2, 2]),
                np.arcsin(r_map[0, 2]),
                np.arctan2(-r_map[0, 1], r_map[0, 0]),
            ]
        )
    return np.array(out)


def test_camera_eo_against_the_truth_at_the_sensor(flight):
    sim, _, out = flight
    t = read_csv(out / "cam.csv")
    ev = sim.events.state
    assert np.array_equal(t["time_s"].round(6), ev[:, 0].round(6))
    x_s, rot = sensor_truth(ev)
    g = geodetic(x_s)
    e, n = Transformer.from_crs(4326, 32633, always_xy=True).transform(g[:, 1], g[:, 0])
    err = np.column_stack([t["easting_m"] - e, t["northing_m"] - n, t["height_m"] - g[:, 2]])
    sd = np.column_stack([t["sd_easting_m"], t["sd_northing_m"], t["sd_height_m"]])
    # The filter's own error: centimetres; honest sigmas.
    assert np.abs(err).max() < 0.05
    z = np.sqrt(np.mean((err / sd) ** 2, axis=0))
    assert np.all((z > 0.7) & (z < 1.3)), z
    opk = expected_opk(rot, g[:, 0], g[:, 1], PHOTOGRAMMETRIC)
    got = np.column_stack([t["omega_deg"], t["phi_deg"], t["kappa_deg"]]) * D
    d_opk = np.angle(np.exp(1j * (got - opk)))
    sd_opk = np.column_stack([t["sd_omega_deg"], t["sd_phi_deg"], t["sd_kappa_deg"]]) * D
    assert np.abs(d_opk).max() < 10 * MGON
    # The attitude errors of one flight are correlated over minutes (the body's own pitch
    # z is 0.65 on this seed): pooled over the three angles 0.7-1.3, each within 0.5-1.5.
    z = np.sqrt(np.mean((d_opk / sd_opk) ** 2, axis=0))
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.3 and np.all((z > 0.5) & (z < 1.5)), z
    # Sensor roll/pitch/heading: of the sensor frame in NED.
    c_ns = [c_en(la * D, lo * D).T @ r for r, la, lo in zip(rot, g[:, 0], g[:, 1], strict=True)]
    heading = np.array([np.arctan2(c[1, 0], c[0, 0]) for c in c_ns])
    assert np.abs(np.angle(np.exp(1j * (t["heading_deg"] * D - heading)))).max() < 10 * MGON


def test_vendor_formats_carry_the_same_eo(flight):
    _, _, out = flight
    t = read_csv(out / "cam.csv")
    pix = np.loadtxt(out / "cam_pix4d.csv", delimiter=",", comments="#", usecols=range(1, 9))
    meta_lines = (out / "cam_metashape.csv").read_text().splitlines()
    assert meta_lines[1].startswith("Label,X,Y,Z,Omega,Phi,Kappa")
    meta = np.array([[float(x) for x in ln.split(",")[1:]] for ln in meta_lines[2:]])
    for table in (pix, meta):
        np.testing.assert_allclose(table[:, 0], t["easting_m"], atol=1e-4)
        np.testing.assert_allclose(table[:, 5], t["kappa_deg"], atol=1e-9)
    np.testing.assert_allclose(pix[:, 7], t["sd_height_m"])


def test_scanner_sbet_is_the_trajectory_carried_to_the_sensor(flight):
    _, _, out = flight
    imu = read_sbet_records(out / "trajectory.sbet")
    lidar = read_sbet_records(out / "lidar.sbet")
    assert lidar.shape == imu.shape and (out / "lidar.smrmsg").is_file()
    k = np.arange(0, imu.shape[0], 997)
    x_s, rot = sensor_truth(imu[k, 0:10])
    g = geodetic(x_s)
    np.testing.assert_allclose(lidar[k, 1] / D, g[:, 0], atol=1e-10)
    np.testing.assert_allclose(lidar[k, 3], g[:, 2], atol=1e-6)
    c_ns = [c_en(la * D, lo * D).T @ r for r, la, lo in zip(rot, g[:, 0], g[:, 1], strict=True)]
    for c, rec in zip(c_ns, lidar[k], strict=True):
        assert np.abs(c_nb(*rec[7:10]) - c).max() < 1e-7


def test_collinearity_with_the_exported_eo_for_both_camera_conventions():
    # Ground points seen from the exact truth in ECEF and from the exported EO in a map
    # frame: a transverse Mercator 1.5 deg off the site (convergence ~1.1 deg), conformal,
    # its point scale factor and the height's scale taken out at each exposure.
    cfg = SimConfig(duration_s=400.0, rest_s=60.0, imu_rate_hz=200.0, events_hz=0.2)
    cfg.sensor_errors = False
    sim = simulate(cfg)
    ev = sim.events.state
    air = ev[ev[:, 3] > cfg.height_m + 280.0]
    assert len(air) >= 20
    lon0 = cfg.lon_deg - 1.5
    k = (
        1.0
        / Proj(f"+proj=tmerc +lon_0={lon0} +ellps=WGS84")
        .get_factors(cfg.lon_deg, cfg.lat_deg)
        .meridional_scale
    )
    crs = f"+proj=tmerc +lon_0={lon0} +k_0={k!r} +ellps=WGS84 +units=m +type=crs"
    to_map = Transformer.from_crs(4979, crs, always_xy=True)
    rng = np.random.default_rng(7)
    for axes_name, axes in (("photogrammetric", PHOTOGRAMMETRIC), ("opencv", OPENCV)):
        sensor = SensorSection(
            name="cam", lever_arm_m=tuple(LEVER), boresight_deg=BORESIGHT, axes=axes_name
        )
        frame = MapFrame(crs=crs)
        events = Events(time_s=air[:, 0], names=[str(i) for i in range(len(air))], source="text")
        table = sensor_table(Trajectory(state=sim.truth.state), events, sensor, frame)
        x_s, rot = sensor_truth(air)
        worst = 0.0
        for i in range(len(air)):
            gd = geodetic(x_s[i : i + 1])[0]
            # Ground points within 30 m of the nadir at the take-off height.
            gx = Transformer.from_crs(4326, crs, always_xy=True).transform(gd[1], gd[0])
            pts = []
            for _ in range(5):
                e, n = gx[0] + rng.uniform(-30, 30), gx[1] + rng.uniform(-30, 30)
                lo, la = Transformer.from_crs(crs, 4326, always_xy=True).transform(e, n)
                pts.append((la, lo, cfg.height_m))
            flying = gd[2] - cfg.height_m
            # Map lengths are lengths on the ellipsoid times the point scale factor; at the
            # ground's height h lengths are (1 + h / R) times those on the ellipsoid.
            scale = Proj(crs).get_factors(gd[1], gd[0]).meridional_scale
            scale /= 1.0 + cfg.height_m / 6_381_000.0
            o, p, kap = table.opk[i]
            r_map = rx(o) @ ry(p) @ rz(kap)
            x0 = table.enh[i]
            for la, lo, h in pts:
                xg = np.array(GEOCENTRIC.transform(lo, la, h))
                v_true = (rot[i] @ axes).T @ (xg - x_s[i])
                xm = np.array(to_map.transform(lo, la, h))
                v_map = r_map.T @ ((xm - x0) / [scale, scale, 1.0])
                worst = max(worst, np.abs(v_true / v_true[2] - v_map / v_map[2])[:2].max())
            assert flying > 250
        assert worst < 1e-6, (axes_name, worst)


def test_projection_and_geoid_against_pyproj_and_the_grid_file():
    lat = np.array([48.2, 47.1, 46.6]) * D
    lon = np.array([16.37, 13.0, 14.3]) * D
    h = np.array([300.0, 1500.0, 800.0])
    f = MapFrame(crs="EPSG:31256")
    t = Transformer.from_crs(4979, "EPSG:31256", always_xy=True)
    e, n = t.transform(lon / D, lat / D, h)[:2]
    got = f.project(lat, lon, h)
    np.testing.assert_allclose(got[:, 0], e, atol=1e-6)
    np.testing.assert_allclose(got[:, 1], n, atol=1e-6)
    # Orthometric: h minus EGM96 bilinearly from Debian's grid file, read here.
    grid = Path("/usr/share/proj/egm96_15.gtx")
    assert grid.is_file(), "Debian's proj-data package is needed (.ci/run installs it)"
    raw = grid.read_bytes()
    lat0, lon0, dlat, dlon = np.frombuffer(raw[:32], ">f8")
    rows, cols = np.frombuffer(raw[32:40], ">i4")
    g = np.frombuffer(raw[40:], ">f4").reshape(rows, cols)
    undulation = []
    for la, lo in zip(lat / D, lon / D, strict=True):
        y, x = (la - lat0) / dlat, ((lo - lon0) % 360) / dlon
        i, j = int(y), int(x)
        fy, fx = y - i, x - j
        undulation.append(
            (1 - fy) * ((1 - fx) * g[i, j] + fx * g[i, j + 1])
            + fy * ((1 - fx) * g[i + 1, j] + fx * g[i + 1, j + 1])
        )
    ortho = MapFrame(crs="EPSG:31256", heights="orthometric").project(lat, lon, h)
    np.testing.assert_allclose(ortho[:, 2], h - np.array(undulation), atol=1e-3)
    assert 40 < undulation[0] < 50  # EGM96 near Vienna
    # Grid north: the convergence of UTM against pyproj's own factors.
    u = MapFrame(crs="EPSG:32633")
    np.testing.assert_allclose(u.convergence(lat, lon), convergence(lat / D, lon / D), atol=1e-9)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--crs", "EPSG:99999"], "unknown CRS 'EPSG:99999'"),
        (
            ["--heights", "orthometric", "--geoid", "no_such_geoid.tif"],
            "geoid grid 'no_such_geoid.tif'",
        ),
        (["--sensor", "nope"], "no sensor 'nope' in the config (sensors: cam, lidar)"),
        (["--events", "LATE"], "event 2 at 999999.000000 s: outside the trajectory"),
    ],
)
def test_bad_export_input_is_one_line_exit_1_and_no_file(flight, tmp_path, args, message):
    _, _, out = flight
    late = tmp_path / "late.txt"
    late.write_text("345700.5\n999999.0\n")
    args = [str(late) if a == "LATE" else a for a in args]
    if "--sensor" not in args:
        args = ["--sensor", "cam", *args]
    target = tmp_path / "eo.csv"
    r = run("export", str(out), *args, "--out", str(target))
    assert r.returncode == 1, r.stderr
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert not target.exists()


@pytest.mark.parametrize("fmt", ["csv", "sbet"])
def test_an_export_into_a_folder_is_refused_naming_it(flight, tmp_path, fmt):
    _, _, out = flight
    folder = tmp_path / "products"
    folder.mkdir()
    sensor = "lidar" if fmt == "sbet" else "cam"
    r = run("export", str(out), "--sensor", sensor, "--format", fmt, "--out", str(folder))
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"{folder}: is a folder" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert list(folder.iterdir()) == []


def test_export_reads_a_finished_folder_with_another_frame(flight, tmp_path):
    sim, _, out = flight
    target = tmp_path / "eo.csv"
    r = run(
        "export",
        str(out),
        "--sensor",
        "cam",
        "--crs",
        "EPSG:31256",
        "--heights",
        "orthometric",
        "--out",
        str(target),
    )
    assert r.returncode == 0, r.stderr
    assert "events" in r.stdout and "EPSG:31256" in r.stdout
    lines = target.read_text().splitlines()
    assert "orthometric heights (geoid" in lines[0]
    assert len(lines) == 2 + len(sim.events)
    r = run(
        "export",
        str(out),
        "--sensor",
        "lidar",
        "--format",
        "sbet",
        "--out",
        str(tmp_path / "l.sbet"),
    )
    assert r.returncode == 0, r.stderr
    # process interpolated the events from the records the passes kept around them (no
    # SBET read back), export from the whole files: the same table to the byte.
    for name in ("cam", "lidar"):
        again = tmp_path / f"{name}.csv"
        assert run("export", str(out), "--sensor", name, "--out", str(again)).returncode == 0
        own = out / FILE_NAMES["csv"].format(name)
        assert again.read_bytes() == own.read_bytes()
        assert len(own.read_text().splitlines()) == 2 + len(sim.events)
    # process wrote the scanner's pair from the passes' records (the core's sink), export
    # from the files: the same geometry, so the same SBET; the smrmsg's sigmas went through
    # the file's arc minutes once more.
    assert (tmp_path / "l.sbet").read_bytes() == (out / "lidar.sbet").read_bytes()
    a = read_smrmsg_records(tmp_path / "l.smrmsg")
    b = read_smrmsg_records(out / "lidar.smrmsg")
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=0)


def test_events_in_gnss_outages_are_flagged_in_summary_and_report(flight):
    _, _, out = flight
    summary = json.loads((out / "summary.json").read_text())
    cam = next(x for x in summary["sensor_products"] if x.startswith("cam "))
    # 30 s outage, events at 1 Hz: 29 or 30 of them inside.
    n = int(re.search(r"(\d+) in GNSS outages", cam).group(1))
    assert 28 <= n <= 30, cam
    html = (out / "report.html").read_text()
    assert "Sensor products" in html and "Sensor cam" in html
    assert (out / "plots" / "sensor_cam.png").is_file()


def test_an_event_in_a_gap_or_outside_is_refused_with_its_number_and_time():
    t = np.concatenate([np.arange(0, 10, 0.01), np.arange(12, 20, 0.01)])
    state = np.zeros((t.size, 10))
    state[:, 0], state[:, 1], state[:, 3] = t, 0.8, 100.0
    traj = Trajectory(state=state)
    with pytest.raises(InputError, match=r"event b at 11.000000 s: in a gap of the trajectory"):
        interpolate(traj, np.array([5.0, 11.0]), ["a", "b"])
    with pytest.raises(InputError, match=r"event 1 at -1.000000 s: outside the trajectory"):
        interpolate(traj, np.array([-1.0]))


def test_time_dependent_datum_transformation_at_the_epoch():
    # ITRF2014 to ETRS89 / UTM 33N: the plate motion since 1989 is in it (~0.7 m by 2026).
    lat, lon, h = np.array([48.2 * D]), np.array([16.37 * D]), np.array([300.0])
    now = MapFrame(crs="EPSG:25833", gnss_frame="EPSG:7912", epoch_year=2026.9)
    then = MapFrame(crs="EPSG:25833", gnss_frame="EPSG:7912", epoch_year=2000.0)
    t = Transformer.from_crs("EPSG:7912", "EPSG:4937", always_xy=True)
    lo, la, hh, _ = t.transform(16.37, 48.2, 300.0, 2026.9)
    e, n = Transformer.from_crs(4326, 25833, always_xy=True).transform(lo, la)
    got = now.project(lat, lon, h)[0]
    np.testing.assert_allclose(got[:2], [e, n], atol=1e-6)
    np.testing.assert_allclose(got[2], hh, atol=1e-6)
    moved = np.linalg.norm(got[:2] - then.project(lat, lon, h)[0, :2])
    assert 0.5 < moved < 0.8, moved


def test_process_refuses_events_outside_the_data_and_sensors_without_sbet(flight, tmp_path):
    _, d, _ = flight
    late = tmp_path / "late.txt"
    late.write_text("345700.5\n999999.0\n")
    text = (d / "process.toml").read_text().replace('events = "events.txt"', f'events = "{late}"')
    bad = d / "late.toml"
    bad.write_text(text)
    r = run("process", str(bad), "--out", str(tmp_path / "o"), "-q")
    assert r.returncode == 1 and "event 2 at 999999.000000 s: outside the trajectory" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "o").exists()
    nosbet = d / "nosbet.toml"
    nosbet.write_text(text.replace("sbet = true", "sbet = false"))
    r = run("process", str(nosbet), "--out", str(tmp_path / "o"), "-q")
    assert r.returncode == 1 and "set [output] sbet = true" in r.stderr, r.stderr
