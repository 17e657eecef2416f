"""The project's map frame through PROJ (pyproj): coordinates in any horizontal CRS,
ellipsoidal or orthometric heights, the meridian convergence, and omega-phi-kappa.

* Horizontal: one ``pyproj.Transformer`` from the GNSS solution's frame (``gnss_frame``,
  default WGS 84, EPSG:4979) to the CRS, with ``only_best`` so that a missing datum grid
  is an error and not a silent ballpark; the observation epoch (decimal year) goes in as
  the time coordinate of time-dependent transformations (e.g. ITRF2014 to ETRS89).
* Heights: ellipsoidal in the CRS's own datum, or orthometric ``H = h - N`` with ``h`` the
  GNSS frame's ellipsoidal height and ``N`` the geoid undulation of a PROJ grid
  (``vgridshift``) at the GNSS position: EGM96 (PROJ-data's ``us_nga_egm96_15.tif``, or
  ``egm96_15.gtx`` of Debian's proj-data) unless another grid (a national geoid) is named.
  The grid must refer to the GNSS frame's ellipsoid (GRS80 / WGS 84).
* Grid north: the convergence ``gamma`` (grid azimuth of true north) by a finite
  difference along the meridian through the same transformer, so datum shifts and any
  projection are covered; a local ENU vector goes into the map frame by ``Rz(-gamma)``.
* Omega-phi-kappa: ``R = Rx(omega) Ry(phi) Rz(kappa)`` takes camera coordinates to the map
  frame (easting, northing, up) — DESIGN.md, "Sensors".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gnssins.errors import InputError
from gnssins.units import DEG

#: The GNSS solution's frame unless the config names another: WGS 84 (3D).
DEFAULT_GNSS_FRAME = "EPSG:4979"
#: EGM96 15' grids by their PROJ-data name and by their older name (Debian's proj-data).
EGM96_GRIDS = ("us_nga_egm96_15.tif", "egm96_15.gtx")
#: Folders searched for PROJ grids besides pyproj's own (Debian's proj-data).
SYSTEM_PROJ_DIRS = ("/usr/share/proj", "/usr/local/share/proj")
#: Step (deg) of the finite difference along the meridian for the convergence (~1 m).
_DLAT_DEG = 1e-5
#: NED to ENU.
C_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def _use_system_grids() -> None:
    import pyproj

    pyproj.network.set_network_enabled(False)
    have = pyproj.datadir.get_data_dir().split(":")
    for d in SYSTEM_PROJ_DIRS:
        if Path(d).is_dir() and d not in have:
            pyproj.datadir.append_data_dir(d)


def _geoid_pipeline(grid: str) -> str:
    return (
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        f"+step +proj=vgridshift +grids={grid} +multiplier=1 "
        "+step +proj=unitconvert +xy_in=rad +xy_out=deg"
    )


def geoid_transformer(grid: str | None) -> tuple[Any, str]:
    """A transformer that returns the undulation N (m) as its z for (lon, lat, 0) in
    degrees, and the grid's name; ``grid`` a file path or a name on PROJ's search path,
    None for EGM96."""
    from pyproj import Transformer
    from pyproj.exceptions import ProjError

    _use_system_grids()
    if grid is None:
        candidates = list(EGM96_GRIDS)
    else:
        p = Path(grid)
        candidates = [str(p.resolve()) if p.exists() else grid]
    for name in candidates:
        try:
            t = Transformer.from_pipeline(_geoid_pipeline(name))
        except ProjError:
            continue
        # PROJ reports a missing grid only when it is first used.
        _, _, z = t.transform(0.0, 0.0, 0.0, errcheck=False)
        if math.isfinite(z):
            return t, name
    if grid is None:
        raise InputError(
            f"no EGM96 geoid grid ({' or '.join(EGM96_GRIDS)}) on PROJ's search path: install "
            "Debian's proj-data package or name a grid with --geoid"
        )
    raise InputError(f"geoid grid {grid!r}: not found or not a PROJ vertical grid")


def decimal_year(gps_week: int, tow_s: float) -> float:
    """Decimal year of a GPS time (for time-dependent transformations)."""
    import datetime as dt

    t = dt.datetime(1980, 1, 6) + dt.timedelta(weeks=gps_week, seconds=tow_s)
    start = dt.datetime(t.year, 1, 1)
    length = (dt.datetime(t.year + 1, 1, 1) - start).total_seconds()
    return t.year + (t - start).total_seconds() / length


@dataclass
class MapFrame:
    """A horizontal CRS with a height system, ready to transform GNSS positions."""

    crs: str
    gnss_frame: str = DEFAULT_GNSS_FRAME
    epoch_year: float | None = None
    heights: str = "ellipsoidal"
    geoid: str | None = None

    def __post_init__(self) -> None:
        from pyproj import CRS, Transformer
        from pyproj.exceptions import CRSError, ProjError

        _use_system_grids()
        if self.heights not in ("ellipsoidal", "orthometric"):
            raise InputError(f"heights {self.heights!r}: ellipsoidal or orthometric")
        try:
            target = CRS.from_user_input(self.crs)
        except CRSError:
            raise InputError(f"unknown CRS {self.crs!r} (an EPSG code or a PROJ string)") from None
        try:
            source = CRS.from_user_input(self.gnss_frame)
        except CRSError:
            raise InputError(f"unknown GNSS frame {self.gnss_frame!r}") from None
        if target.is_compound or target.is_vertical or target.is_geocentric:
            raise InputError(
                f"CRS {self.crs!r}: give a horizontal (projected or geographic) CRS; heights "
                "come from --heights and --geoid"
            )
        if not source.is_geographic:
            raise InputError(f"GNSS frame {self.gnss_frame!r}: must be a geographic CRS")
        self.name = target.name
        self.geographic = target.is_geographic
        try:
            self._t = Transformer.from_crs(
                source.to_3d(), target.to_3d(), always_xy=True, only_best=True
            )
        except ProjError as e:
            raise InputError(f"CRS {self.crs!r}: no usable transformation ({e})") from None
        self._geoid, self.geoid_name = (None, "")
        if self.heights == "orthometric":
            self._geoid, self.geoid_name = geoid_transformer(self.geoid)

    def _transform(self, lon_deg: np.ndarray, lat_deg: np.ndarray, h: np.ndarray) -> tuple:
        if self.epoch_year is None:
            return self._t.transform(lon_deg, lat_deg, h, errcheck=True)
        tt = np.full(np.shape(lon_deg), self.epoch_year)
        return self._t.transform(lon_deg, lat_deg, h, tt, errcheck=True)[:3]

    def project(self, lat_rad: np.ndarray, lon_rad: np.ndarray, h_m: np.ndarray) -> np.ndarray:
        """(m, 3) easting, northing (or lon, lat in deg for a geographic CRS) and height
        in the height system."""
        from pyproj.exceptions import ProjError

        lon, lat = np.asarray(lon_rad) / DEG, np.asarray(lat_rad) / DEG
        h = np.asarray(h_m, dtype=float)
        try:
            x, y, z = self._transform(lon, lat, h)
        except ProjError as e:
            raise InputError(f"CRS {self.crs!r}: the transformation failed ({e})") from None
        x, y, z = (np.asarray(a, dtype=float) for a in (x, y, z))
        if self._geoid is not None:
            _, _, n = self._geoid.transform(lon, lat, np.zeros_like(lon), errcheck=False)
            n = np.asarray(n, dtype=float)
            if not np.all(np.isfinite(n)):
                i = int(np.flatnonzero(~np.isfinite(n))[0])
                raise InputError(
                    f"geoid grid {self.geoid_name}: no value at lat {lat.flat[i]:.6f}, "
                    f"lon {lon.flat[i]:.6f} (outside the grid)"
                )
            z = h - n
        out = np.column_stack([x, y, z])
        if not np.all(np.isfinite(out)):
            raise InputError(f"CRS {self.crs!r}: positions outside its area of use")
        return out

    def convergence(self, lat_rad: np.ndarray, lon_rad: np.ndarray) -> np.ndarray:
        """(m,) grid azimuth of true north (rad): the meridian convergence."""
        if self.geographic:
            return np.zeros(np.shape(lat_rad))
        lon, lat = np.asarray(lon_rad) / DEG, np.asarray(lat_rad) / DEG
        zero = np.zeros_like(lon)
        x0, y0, _ = self._transform(lon, lat - _DLAT_DEG / 2, zero)
        x1, y1, _ = self._transform(lon, lat + _DLAT_DEG / 2, zero)
        return np.arctan2(np.asarray(x1) - x0, np.asarray(y1) - y0)

    def describe(self) -> str:
        """One line: CRS, height system and geoid grid, GNSS frame and epoch."""
        heights = (
            "ellipsoidal heights"
            if self.heights == "ellipsoidal"
            else (f"orthometric heights (geoid {self.geoid_name})")
        )
        epoch = f" at epoch {self.epoch_year:.3f}" if self.epoch_year is not None else ""
        return f"CRS {self.crs} ({self.name}), {heights}, GNSS frame {self.gnss_frame}{epoch}"


def rz(a: np.ndarray) -> np.ndarray:
    """(m, 3, 3) active rotations about z by angles a (rad)."""
    c, s = np.cos(a), np.sin(a)
    r = np.zeros((np.size(a), 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
    return r


def camera_to_map(c_ns: np.ndarray, gamma: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(m, 3, 3) camera-to-map rotations: ``Rz(-gamma) C_enu_ned C_ns M`` (M: the camera
    axes in the sensor frame, :data:`gnssins.products.sensor.CAMERA_AXES`)."""
    return rz(-np.asarray(gamma)) @ C_ENU_NED @ c_ns @ axes


def omega_phi_kappa(r: np.ndarray) -> np.ndarray:
    """(m, 3) omega, phi, kappa (rad) of (m, 3, 3) rotations ``Rx(omega) Ry(phi) Rz(kappa)``."""
    phi = np.arcsin(np.clip(r[:, 0, 2], -1.0, 1.0))
    omega = np.arctan2(-r[:, 1, 2], r[:, 2, 2])
    kappa = np.arctan2(-r[:, 0, 1], r[:, 0, 0])
    return np.column_stack([omega, phi, kappa])
