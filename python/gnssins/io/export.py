"""Trajectory products for mapping software besides the contract's CSV: the same table in
ECEF or UTM coordinates (pyproj, WGS84), and a KML track for Google Earth.

* ``trajectory_ecef.csv``: ``time_s, x_m, y_m, z_m, vx_mps, vy_mps, vz_mps`` (ECEF), then
  roll, pitch, heading (deg) and the sd columns of the contract (north, east, down ...).
* ``trajectory_utm.csv``: ``time_s, easting_m, northing_m, height_m`` (ellipsoidal),
  velocity north/east/down, roll, pitch, heading (deg, from true north), sd columns; the
  zone is in the first header line (``# UTM zone 33N, EPSG:32633``).
* ``trajectory.kml``: the track as a line (at most ``max_points`` vertices), clamped to
  the ground — KML altitudes are above the geoid, the trajectory's above the ellipsoid.
"""

from __future__ import annotations

import os

# html's escape, not xml.sax.saxutils's: that imports urllib.request and with it
# http.client and email (about 17 ms of every run's start).
from html import escape

import numpy as np

from gnssins import _core
from gnssins.io._util import atomic_file, write_csv
from gnssins.io.trajectory import _SD_FMT, SD_COLUMNS, Trajectory
from gnssins.units import DEG

_ATT = ("roll_deg", "pitch_deg", "heading_deg")


def utm_zone(lat_deg: float, lon_deg: float) -> tuple[int, bool]:
    """The standard UTM zone (1-60) of a point and whether it is north of the equator
    (the Norway and Svalbard exceptions are not applied)."""
    lon = (lon_deg + 180.0) % 360.0 - 180.0
    return int((lon + 180.0) // 6.0) % 60 + 1, lat_deg >= 0.0


def utm_epsg(zone: int, north: bool) -> int:
    """EPSG code of a WGS84 UTM zone."""
    if not 1 <= zone <= 60:
        raise ValueError(f"UTM zone must be 1..60, got {zone}")
    return (32600 if north else 32700) + zone


def to_utm(lat_rad: np.ndarray, lon_rad: np.ndarray, zone: int, north: bool) -> np.ndarray:
    """(n, 2) easting, northing (m) in the given WGS84 UTM zone."""
    from pyproj import Transformer  # on first use: `process` without map products skips it

    t = Transformer.from_crs(4326, utm_epsg(zone, north), always_xy=True)
    e, n = t.transform(np.asarray(lon_rad) / DEG, np.asarray(lat_rad) / DEG)
    return np.column_stack([e, n])


def to_ecef(state: np.ndarray) -> np.ndarray:
    """(n, 6) ECEF position (m) and velocity (m/s) of core states."""
    out = np.empty((state.shape[0], 6))
    for i, s in enumerate(state):
        out[i, 0:3] = _core.geodetic_to_ecef(s[1], s[2], s[3])
    lat, lon = state[:, 1], state[:, 2]
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    vn, ve, vd = state[:, 4], state[:, 5], state[:, 6]
    # c_en columns: north, east, down in ECEF.
    out[:, 3] = -sl * co * vn - so * ve - cl * co * vd
    out[:, 4] = -sl * so * vn + co * ve - cl * so * vd
    out[:, 5] = cl * vn - sl * vd
    return out


def _write_table(
    path: str | os.PathLike[str],
    traj: Trajectory,
    head: np.ndarray,
    names: list[str],
    fmt: list[str],
    comment: str = "",
) -> None:
    att = traj.state[:, 7:10] / DEG
    table = np.column_stack([traj.state[:, 0], head, att])
    names = ["time_s", *names, *_ATT]
    fmt = ["%.6f", *fmt, "%.9f", "%.9f", "%.9f"]
    if traj.sd is not None:
        sd = np.array(traj.sd, dtype=float, copy=True)
        sd[:, 6:9] /= DEG
        table = np.column_stack([table, sd])
        names += SD_COLUMNS
        fmt += _SD_FMT
    header = (comment + "\n" if comment else "") + ",".join(names)
    write_csv(path, table, fmt, header)


def write_trajectory_ecef_csv(path: str | os.PathLike[str], traj: Trajectory) -> None:
    """The trajectory with ECEF position and velocity."""
    _write_table(
        path,
        traj,
        to_ecef(traj.state),
        ["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps"],
        ["%.4f"] * 3 + ["%.6f"] * 3,
    )


def write_trajectory_utm_csv(
    path: str | os.PathLike[str], traj: Trajectory, zone: int | None = None
) -> tuple[int, bool]:
    """The trajectory in UTM (zone of the first epoch unless given; hemisphere of the first
    epoch); returns the zone used."""
    s = traj.state
    z, north = utm_zone(s[0, 1] / DEG, s[0, 2] / DEG)
    if zone:
        z = zone
    en = to_utm(s[:, 1], s[:, 2], z, north)
    _write_table(
        path,
        traj,
        np.column_stack([en, s[:, 3:7]]),
        ["easting_m", "northing_m", "height_m", "vn_mps", "ve_mps", "vd_mps"],
        ["%.4f", "%.4f", "%.5f", "%.6f", "%.6f", "%.6f"],
        comment=f"# UTM zone {z}{'N' if north else 'S'}, EPSG:{utm_epsg(z, north)}, "
        "WGS84 ellipsoidal height",
    )
    return z, north


def write_kml(
    path: str | os.PathLike[str],
    traj: Trajectory,
    name: str = "gnssins trajectory",
    max_points: int = 20000,
) -> None:
    """The track as a KML line string (plan view; see the module notes on heights)."""
    s = traj.state
    step = max(1, -(-s.shape[0] // max_points))
    pts = s[::step]
    if pts[-1, 0] != s[-1, 0]:
        pts = np.vstack([pts, s[-1:]])
    # Degrees as Python floats formatted by one bound method: 4x faster than an f-string
    # per numpy scalar, the same text.
    lat_deg, lon_deg = (pts[:, 1] / DEG).tolist(), (pts[:, 2] / DEG).tolist()
    coords = "\n".join(map("{:.9f},{:.9f},0".format, lon_deg, lat_deg))
    # ``&``, ``<`` and ``>`` as entities; quotes need none in element text.
    title = escape(name, quote=False)
    text = f"""<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2">
<Document>
<name>{title}</name>
<Style id="track"><LineStyle><color>ff0000ff</color><width>2</width></LineStyle></Style>
<Placemark>
<name>{title}</name>
<description>{s.shape[0]} epochs, {s[0, 0]:.3f} .. {s[-1, 0]:.3f} s GPS</description>
<styleUrl>#track</styleUrl>
<LineString>
<tessellate>1</tessellate>
<altitudeMode>clampToGround</altitudeMode>
<coordinates>
{coords}
</coordinates>
</LineString>
</Placemark>
</Document>
</kml>
"""
    with atomic_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
