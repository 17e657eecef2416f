"""ECEF and UTM trajectory tables and the KML track."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gnssins import _core
from gnssins.io.export import (
    to_ecef,
    to_utm,
    utm_zone,
    write_kml,
    write_trajectory_ecef_csv,
    write_trajectory_utm_csv,
)
from gnssins.io.trajectory import Trajectory
from gnssins.units import DEG


def traj(n=50):
    t = 345600 + 0.1 * np.arange(n)
    s = np.zeros((n, 10))
    s[:, 0] = t
    s[:, 1] = (48.2 + 1e-5 * np.arange(n)) * DEG
    s[:, 2] = 16.37 * DEG
    s[:, 3] = 300.0
    s[:, 4:7] = [10.0, -5.0, 1.0]
    s[:, 9] = 0.5
    return Trajectory(state=s, sd=np.full((n, 9), 0.01))


def test_utm_of_central_meridians_and_zones():
    assert utm_zone(48.2, 16.37) == (33, True)
    assert utm_zone(-33.9, 18.4) == (34, False)
    assert utm_zone(0.0, 180.0) == (1, True)
    # On a central meridian at the equator: false easting, zero northing.
    np.testing.assert_allclose(
        to_utm(np.array([0.0]), np.array([3.0 * DEG]), 31, True), [[500000.0, 0.0]], atol=1e-6
    )
    np.testing.assert_allclose(
        to_utm(np.array([0.0]), np.array([15.0 * DEG]), 33, False),
        [[500000.0, 10_000_000.0]],
        atol=1e-6,
    )


def test_ecef_position_and_velocity():
    t = traj()
    e = to_ecef(t.state)
    np.testing.assert_allclose(
        e[0, :3], _core.geodetic_to_ecef(*t.state[0, 1:4]), rtol=0, atol=1e-6
    )
    # Speed is frame independent, and the velocity is orthogonal to north x east ... checked
    # against a finite difference of the ECEF positions of a moving state.
    np.testing.assert_allclose(
        np.linalg.norm(e[:, 3:6], axis=1), np.linalg.norm(t.state[:, 4:7], axis=1)
    )
    s = t.state[:1].copy()
    lat, lon, h = s[0, 1:4]
    m, n = (x[0] for x in _core.radii(np.array([lat])))
    dt = 1e-3
    later = (
        lat + s[0, 4] * dt / (m + h),
        lon + s[0, 5] * dt / ((n + h) * np.cos(lat)),
        h - s[0, 6] * dt,
    )
    fd = (
        np.array(_core.geodetic_to_ecef(*later)) - np.array(_core.geodetic_to_ecef(lat, lon, h))
    ) / dt
    np.testing.assert_allclose(to_ecef(s)[0, 3:6], fd, atol=1e-5)


def test_frame_tables_and_kml(tmp_path):
    t = traj()
    write_trajectory_ecef_csv(tmp_path / "e.csv", t)
    head = (tmp_path / "e.csv").read_text().splitlines()[0]
    assert head.startswith("time_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,roll_deg")
    a = np.loadtxt(tmp_path / "e.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(a[:, 1:4], to_ecef(t.state)[:, :3], atol=1e-4)
    zone = write_trajectory_utm_csv(tmp_path / "u.csv", t)
    assert zone == (33, True)
    lines = (tmp_path / "u.csv").read_text().splitlines()
    assert lines[0] == "# UTM zone 33N, EPSG:32633, WGS84 ellipsoidal height"
    u = np.loadtxt(tmp_path / "u.csv", delimiter=",", skiprows=2)
    np.testing.assert_allclose(
        np.diff(u[:, 2]), 1e-5 * DEG * 6.37e6, rtol=0.01
    )  # ~1.1 m north per epoch
    assert u[0, 9] == pytest.approx(0.5 / DEG)
    write_kml(tmp_path / "t.kml", t, max_points=20)
    root = ET.parse(tmp_path / "t.kml").getroot()
    coords = root.find(".//{http://www.opengis.net/kml/2.2}coordinates").text.split()
    assert 2 <= len(coords) <= 21
    lon, lat, _ = (float(x) for x in coords[-1].split(","))
    assert (lat, lon) == pytest.approx((t.state[-1, 1] / DEG, 16.37))


def test_kml_name_is_escaped(tmp_path):
    """A track name with XML's special characters comes back as written."""
    name = 'Flight 3 <north> & "south"'
    write_kml(tmp_path / "t.kml", traj(), name=name, max_points=5)
    root = ET.parse(tmp_path / "t.kml").getroot()
    ns = "{http://www.opengis.net/kml/2.2}"
    assert root.find(f"{ns}Document/{ns}name").text == name
    assert root.find(f".//{ns}Placemark/{ns}name").text == name
