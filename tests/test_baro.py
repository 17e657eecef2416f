"""The barometer: the standard atmosphere against its published table, the reader on
real and broken files, and a simulated flight whose vertical it holds through a GNSS
outage (error against truth and the filter's own sigma)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnssins.config import IMU_PROFILES, BaroSection, FilterSection, LeverArmSection, ProcessConfig
from gnssins.errors import FileFormatError
from gnssins.io.baro import height_pressure, pressure_height, read_baro
from gnssins.io.gnss import GnssPositions
from gnssins.run.inputs import read_baro_file
from gnssins.run.process import run, summary
from gnssins.sim import SimConfig, profile_errors, simulate

from .test_filter import rms
from .test_motion import deviation

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
VN310 = REAL / "instinct-tckf"


def test_the_standard_atmosphere_is_its_table():
    # ICAO standard atmosphere (ISO 2533): pressure at 0, 1000, 5000 and 11000 m.
    h = np.array([0.0, 1000.0, 5000.0, 11000.0])
    p = np.array([101325.0, 89874.6, 54019.9, 22632.1])
    assert np.allclose(height_pressure(h), p, atol=2.0)
    assert np.allclose(pressure_height(p), h, atol=0.3)
    # Round trip to a micrometre.
    x = np.linspace(-400.0, 10000.0, 101)
    assert np.max(np.abs(pressure_height(height_pressure(x)) - x)) < 1e-6


def test_a_pressure_file_becomes_heights_with_their_sigmas(tmp_path):
    t = 345600.0 + np.arange(5) * 0.1
    p = height_pressure(np.array([300.0, 300.1, 300.2, 300.3, 300.4]))
    f = tmp_path / "baro.txt"
    np.savetxt(f, np.column_stack([t, p, np.full(5, 2.0)]), header="t p sd")
    a, what = read_baro(f)
    assert what == "pressure"
    assert np.allclose(a[:, 1], [300.0, 300.1, 300.2, 300.3, 300.4], atol=1e-6)
    # 2 Pa near 300 m: about 0.17 m (the pressure falls by about 11.7 Pa per metre there).
    assert a[0, 2] == pytest.approx(2.0 / 11.72, rel=0.01)
    # Heights are taken as they are.
    np.savetxt(f, np.column_stack([t, np.arange(5.0), np.full(5, 0.3)]))
    a, what = read_baro(f)
    assert what == "height" and np.array_equal(a[:, 1], np.arange(5.0))


@pytest.mark.parametrize(
    ("rows", "message", "line"),
    [
        ("1 100000 2\n0.5 100000 2\n", "time does not increase", 2),
        ("1 100000 2\n2 100000 0\n", "standard deviation must be positive", 2),
        ("1 100000 2\n2 5 2\n3 100000 2\n", "pressure_unit", 2),
        ("1 100000\n", "columns", 1),
    ],
)
def test_a_broken_barometer_file_is_refused_naming_its_line(tmp_path, rows, message, line):
    f = tmp_path / "baro.txt"
    f.write_text(rows)
    with pytest.raises(FileFormatError) as e:
        read_baro(f, quantity="pressure")
    assert message in str(e.value) and f"line {line}" in str(e.value), str(e.value)


@pytest.mark.skipif(not VN310.is_dir(), reason="shared real data not present")
def test_the_vn310_pressure_column_reads_as_a_steady_height():
    """The static VN-310 record (INSTINCT's TCKF test data): its pressure column (kPa)
    read through a [baro] layout gives a steady height near the receiver's own."""
    b = BaroSection(
        delimiter=",",
        skip_lines=1,
        time_column=4,
        value_column=21,
        sd_column=0,
        sd=0.002,
        pressure_unit="kPa",
    )
    notes: list[str] = []
    a = read_baro_file(VN310 / "vn310-imu.csv", ProcessConfig(baro=b), notes)
    what = "pressure" if "barometric pressures" in notes[0] else "height"
    gnss = np.loadtxt(VN310 / "vn310-gnss.csv", delimiter=",", skiprows=1, usecols=(16,))
    h, height = np.median(a[:, 1]), np.median(gnss)
    print(f"{len(a)} pressures: height {h:.2f} m, sd {np.std(a[:, 1]):.3f} m; GNSS {height:.2f} m")
    assert what == "pressure" and len(a) > 1000
    # Standard-atmosphere height against ellipsoidal: the geoid (about 48 m at Stuttgart)
    # and the day's weather apart, tens of metres, not hundreds.
    assert abs(h - height) < 150.0
    # The sensor's noise (1.11 m measured; its pressures step by 10-12 Pa, about 1 m).
    assert np.std(a[:, 1]) < 2.0
    assert np.all(np.diff(a[:, 0]) > 0)


@pytest.fixture(scope="module")
def outage_flight():
    """A tactical-grade flight with a barometer at 10 Hz and a 90 s GNSS outage."""
    return simulate(
        SimConfig(
            duration_s=900.0,
            rest_s=120.0,
            imu_rate_hz=100.0,
            seed=11,
            baro_rate_hz=10.0,
            outages_s=[(400.0, 490.0)],
            **profile_errors("tactical"),
        )
    )


def test_the_barometer_holds_the_vertical_through_a_gnss_outage(outage_flight):
    sim = outage_flight
    assert sim.baro is not None and sim.baro_bias_m is not None
    a, _ = read_baro_array(sim.baro)
    cfg = ProcessConfig(
        imu=IMU_PROFILES["tactical"],
        lever_arm=LeverArmSection(antenna_m=sim.config.lever_arm_m),
        filter=FilterSection(states=["accel_bias", "gyro_drift"]),
        baro=BaroSection(bias_drift_sd_m=0.5 / np.sqrt(2.0), bias_drift_time_s=3600.0),
    )
    t0 = sim.config.time0_s
    gnss: GnssPositions = sim.gnss
    plain = run(cfg, sim.imu, gnss)
    aided = run(cfg, sim.imu, gnss, baro=a)
    out = {}
    for name, r in (("plain", plain), ("baro", aided)):
        for label, traj in (("forward", r.forward), ("smoothed", r.trajectory)):
            d = deviation(traj, sim)
            w = (traj.time > t0 + 400.0) & (traj.time < t0 + 490.0)
            out[name, label] = (rms(d[w, 2]), rms(d[w, 2] / traj.sd[w, 2]))
    print({k: f"{v[0]:.3f} m ({v[1]:.2f} sigma)" for k, v in out.items()})
    # Measured on seeds 11-16: forward 0.46-1.95 m without, 0.07-0.11 m with the barometer
    # (0.74-1.04 sigma); smoothed 0.028-0.075 m without, 0.020-0.067 m with (0.58-1.64
    # sigma, rms 1.23 over the six: the outage window's errors are correlated over its
    # whole length, so one flight's ratio scatters).
    err, ratio = out["baro", "forward"]
    assert err < 0.5 * out["plain", "forward"][0] and 0.6 < ratio < 1.4, out
    err, ratio = out["baro", "smoothed"]
    assert err < 0.1 and 0.3 < ratio < 2.0, out
    s = summary(aided)
    assert s["measurements"]["baro"]["used"] > 1500 and s["measurements"]["baro"]["rejected"] == 0
    assert s["states"][-1] == "baro_bias"


def read_baro_array(table: np.ndarray) -> tuple[np.ndarray, str]:
    """The simulator's barometer (time, pressure, sd in Pa) through the file reader."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "baro.txt"
        np.savetxt(f, table)
        return read_baro(f)


def test_simulate_writes_a_barometer_that_process_reads_from_its_config(tmp_path):
    import json
    import subprocess
    import sys

    gnssins = [sys.executable, "-m", "gnssins"]
    sim = tmp_path / "sim"
    args = ["simulate", "--out", str(sim), "--duration", "600", "--rest", "120"]
    args += ["--imu-rate", "100", "--baro", "5"]
    subprocess.run([*gnssins, *args], check=True, capture_output=True)
    assert (sim / "baro.txt").is_file()
    assert 'baro = "baro.txt"' in (sim / "process.toml").read_text()
    out = tmp_path / "out"
    subprocess.run(
        [*gnssins, "process", str(sim / "process.toml"), "--out", str(out)],
        check=True,
        capture_output=True,
    )
    s = json.loads((out / "summary.json").read_text())
    assert s["measurements"]["baro"]["used"] > 900 and s["states"][-1] == "baro_bias"
    assert any("barometric pressures" in n for n in s["input_notes"])
    assert "[baro]" in (out / "config.resolved.toml").read_text()
    # A missing barometer file: one line naming it, no output.
    cfg = (sim / "process.toml").read_text().replace('"baro.txt"', '"nothere.txt"')
    (sim / "bad.toml").write_text(cfg)
    r = subprocess.run(
        [*gnssins, "process", str(sim / "bad.toml"), "--out", str(tmp_path / "bad")],
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0 and "nothere.txt: no such file" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "bad").exists()
