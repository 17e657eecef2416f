"""GNSS position solutions: RTKLIB ``.pos`` and the KF-GINS GNSS text format.

In memory a solution is a :class:`GnssPositions`: GPS time (seconds of the week of the
first epoch, continuing past a week rollover), latitude and longitude (rad), ellipsoidal
height (m), per-epoch standard deviations north/east/up (m).

* RTKLIB ``.pos`` (geodetic solution): header lines start with ``%``; the last header
  line names the columns. Time as ``yyyy/mm/dd hh:mm:ss.sss`` or ``week tow``, in GPST
  (UTC is converted with the leap-second table below). Then lat (deg), lon (deg),
  height (m), Q, ns, sdn, sde, sdu (m), and optional further columns.
* KF-GINS GNSS text: whitespace-separated, 7 columns: GPS seconds of week, lat (deg),
  lon (deg), height (m), std north, east, down (m).
* Generic text/CSV (:class:`GnssTextLayout`): any delimiter and header lines, the
  columns of time, latitude, longitude, height and (optionally) the sigmas north, east,
  up; angles in degrees or radians; a time scale; a constant sigma where the file has none.
"""

from __future__ import annotations

import datetime as dt
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gnssins import _core
from gnssins.errors import FileFormatError
from gnssins.io._util import (
    atomic_file,
    check_increasing,
    parse_numeric_rows,
    read_laid_out_table,
    read_lines,
)
from gnssins.units import DEG, WEEK_S

#: Start of GPS time.
GPS_EPOCH = dt.datetime(1980, 1, 6)
#: The last GPS week before 2100: a later (or negative) week is a damaged time stamp.
MAX_GPS_WEEK = 6260
#: GPS - UTC (s) from each date on (IERS Bulletin C; 18 s since 2017-01-01).
LEAP_SECONDS: tuple[tuple[dt.datetime, int], ...] = (
    (dt.datetime(1981, 7, 1), 1),
    (dt.datetime(1982, 7, 1), 2),
    (dt.datetime(1983, 7, 1), 3),
    (dt.datetime(1985, 7, 1), 4),
    (dt.datetime(1988, 1, 1), 5),
    (dt.datetime(1990, 1, 1), 6),
    (dt.datetime(1991, 1, 1), 7),
    (dt.datetime(1992, 7, 1), 8),
    (dt.datetime(1993, 7, 1), 9),
    (dt.datetime(1994, 7, 1), 10),
    (dt.datetime(1996, 1, 1), 11),
    (dt.datetime(1997, 7, 1), 12),
    (dt.datetime(1999, 1, 1), 13),
    (dt.datetime(2006, 1, 1), 14),
    (dt.datetime(2009, 1, 1), 15),
    (dt.datetime(2012, 7, 1), 16),
    (dt.datetime(2015, 7, 1), 17),
    (dt.datetime(2017, 1, 1), 18),
)

KFGINS_GNSS_COLUMNS = 7
#: Solution columns after the time stamp, in RTKLIB's order (the header may reorder them).
_POS_COLUMNS = (
    "lat", "lon", "height", "q", "ns", "sdn", "sde", "sdu", "sdne", "sdeu", "sdun",
    "age", "ratio", "vn", "ve", "vu", "sdvn", "sdve", "sdvu",
)  # fmt: skip
_COL = {name: i for i, name in enumerate(_POS_COLUMNS)}


@dataclass(frozen=True)
class GnssPositions:
    """A GNSS position solution, SI units; arrays of shape (n,) or (n, 3)."""

    time_s: np.ndarray
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    height_m: np.ndarray
    sd_neu_m: np.ndarray
    #: GPS week of ``time_s = 0``, when the file tells it.
    week: int | None = None
    #: RTKLIB quality flag per epoch (1 fix, 2 float, ...), when the file has it.
    quality: np.ndarray | None = None
    #: (n, 3) covariances north-east, east-up, up-north (m^2), when the file has them.
    cov_neu_m2: np.ndarray | None = None
    #: (n, 3) velocity north, east, up (m/s) and (n, 3) its sigmas, when the file has them.
    vel_neu_mps: np.ndarray | None = None
    vel_sd_neu_mps: np.ndarray | None = None
    #: Whether ``sd_neu_m`` is the solution's own per-epoch sigma (False: one configured
    #: value for every epoch, the file having none).
    sd_from_file: bool = True
    #: Satellites used and the ambiguity ratio test per epoch, when the file has them.
    satellites: np.ndarray | None = None
    ratio: np.ndarray | None = None

    @classmethod
    def empty(cls) -> GnssPositions:
        """A solution without epochs (a run from a known start point)."""
        z = np.zeros(0)
        return cls(time_s=z, lat_rad=z, lon_rad=z, height_m=z, sd_neu_m=np.zeros((0, 3)))

    def subset(self, keep: np.ndarray) -> GnssPositions:
        """The epochs where ``keep`` (a boolean mask) is true."""

        def take(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[keep]

        return GnssPositions(
            time_s=self.time_s[keep],
            lat_rad=self.lat_rad[keep],
            lon_rad=self.lon_rad[keep],
            height_m=self.height_m[keep],
            sd_neu_m=self.sd_neu_m[keep],
            week=self.week,
            quality=take(self.quality),
            cov_neu_m2=take(self.cov_neu_m2),
            vel_neu_mps=take(self.vel_neu_mps),
            vel_sd_neu_mps=take(self.vel_sd_neu_mps),
            sd_from_file=self.sd_from_file,
            satellites=take(self.satellites),
            ratio=take(self.ratio),
        )

    def __len__(self) -> int:
        return int(self.time_s.shape[0])


def gps_to_datetime(week: int, tow: float) -> dt.datetime:
    """Calendar date and time (GPST) of a GPS week and time of week."""
    return GPS_EPOCH + dt.timedelta(weeks=week, seconds=tow)


def datetime_to_gps(t: dt.datetime) -> tuple[int, float]:
    """GPS week and time of week of a calendar date and time in GPST."""
    d = t - GPS_EPOCH
    # From the integer parts, not total_seconds(): a float of ~1e9 s keeps only 0.2 us.
    week, day = divmod(d.days, 7)
    return week, day * 86_400.0 + d.seconds + d.microseconds * 1e-6


def gps_minus_utc(t: dt.datetime) -> int:
    """Leap seconds GPS - UTC at UTC time ``t``."""
    offset = 0
    for since, value in LEAP_SECONDS:
        if t >= since:
            offset = value
    return offset


def write_rtklib_pos(path: str | os.PathLike[str], g: GnssPositions, week: int) -> None:
    """Writes an RTKLIB-style geodetic ``.pos`` file with calendar GPST time stamps."""
    q = g.quality if g.quality is not None else np.ones(len(g), dtype=int)
    lines = [
        "% program   : gnssins (simulated GNSS solution)",
        "% pos mode  : simulated",
        "% elev mask : n/a",
        "% (lat/lon/height=WGS84/ellipsoidal,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp)",
        "%  GPST                  latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)"
        "   sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio",
    ]
    for i in range(len(g)):
        t = gps_to_datetime(week, float(g.time_s[i]))
        stamp = t.strftime("%Y/%m/%d %H:%M:%S.") + f"{t.microsecond // 1000:03d}"
        sd = g.sd_neu_m[i]
        lines.append(
            f"{stamp} {g.lat_rad[i] / DEG:14.9f} {g.lon_rad[i] / DEG:14.9f} "
            f"{g.height_m[i]:10.4f} {int(q[i]):3d} {10:3d} {sd[0]:8.4f} {sd[1]:8.4f} "
            f"{sd[2]:8.4f} {0.0:8.4f} {0.0:8.4f} {0.0:8.4f} {0.0:6.2f} {0.0:6.1f}"
        )
    with atomic_file(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _pos_column_map(header: str | None) -> dict[str, int]:
    """Positions of the solution columns after the time stamp, from the header line."""
    default = {name: i for i, name in enumerate(_POS_COLUMNS)}
    if header is None:
        return default
    names = header.lstrip("%").split()
    # The time stamp is one header word ("GPST"/"UTC") but two data fields.
    keys = {
        "latitude(deg)": "lat",
        "longitude(deg)": "lon",
        "height(m)": "height",
        "q": "q",
        "ns": "ns",
        "age(s)": "age",
        "ratio": "ratio",
        "vn(m/s)": "vn",
        "ve(m/s)": "ve",
        "vu(m/s)": "vu",
    }
    for name in ("sdn", "sde", "sdu", "sdne", "sdeu", "sdun", "sdvn", "sdve", "sdvu"):
        keys[name] = name
        keys[f"{name}(m)"] = name
        keys[f"{name}(m/s)"] = name
    found: dict[str, int] = {}
    for i, n in enumerate(names[1:]):
        k = keys.get(n.lower())
        if k is not None:
            found[k] = i
    if not {"lat", "lon", "height"} <= found.keys():
        return default
    return found


def _pos_fields_needed(cols: dict[str, int]) -> int:
    """Fields after the time stamp a row needs: up to the position's last."""
    return max(cols[k] for k in ("lat", "lon", "height")) + 1


def read_rtklib_pos(path: str | os.PathLike[str]) -> GnssPositions:
    """Reads an RTKLIB geodetic ``.pos`` file (calendar or week/tow GPST or UTC): clean
    files by the core's table reader at once, any other line by line (which names the
    line at fault)."""
    p = Path(path)
    lead = _pos_leading_lines(p)
    if lead is not None:
        header, first = lead
        cols = _pos_column_map(header)
        utc = header is not None and header.lstrip("%").split()[0] == "UTC"
        fast = _pos_rows_at_once(p, cols, utc, "/" in first.split()[0])
        if fast is not None:
            times, values, week0, linenos = fast
            return _pos_solution(p, linenos, times, values, week0)
    lines = read_lines(p)
    header = None
    utc = False
    data: list[tuple[int, list[str]]] = []
    for i, s in enumerate(lines, start=1):
        st = s.strip()
        if not st:
            continue
        if st.startswith("%"):
            if "latitude(deg)" in st:
                header = st
                utc = st.lstrip("%").split()[0] == "UTC"
            if "x-ecef" in st.lower():
                raise FileFormatError(
                    p, "ECEF solutions are not supported; export lat/lon/height", i
                )
            continue
        data.append((i, st.split()))
    if not data:
        raise FileFormatError(p, "no solution epochs")
    cols = _pos_column_map(header)
    need = _pos_fields_needed(cols)
    times, values, week0 = _pos_rows_one_by_one(p, data, cols, utc, need)
    linenos = np.array([n for n, _ in data])
    bad = np.flatnonzero(~np.all(np.isfinite(values[:, :3]), axis=1))
    if bad.size:
        raise FileFormatError(p, "non-finite position", int(linenos[bad[0]]))
    return _pos_solution(p, linenos, times, values, week0)


def _pos_leading_lines(p: Path) -> tuple[str | None, str] | None:
    """The column header (None without one) and the first data line of a .pos file, or
    None when the leading comment block holds no data line, names ECEF columns or is not
    text (the line-by-line reader then tells why)."""
    header = None
    try:
        with p.open(encoding="utf-8", errors="strict") as f:
            for line in f:
                st = line.strip()
                if not st:
                    continue
                if not st.startswith("%"):
                    return header, st
                if "x-ecef" in st.lower():
                    return None
                if "latitude(deg)" in st:
                    header = st
    except (OSError, UnicodeDecodeError):
        return None
    return None


def _pos_rows_at_once(
    p: Path, cols: dict[str, int], utc: bool, calendar: bool
) -> tuple[np.ndarray, np.ndarray, int, np.ndarray] | None:
    """Times (s of the first epoch's week), the (n, len(_POS_COLUMNS)) values, the first
    week and the line numbers of a .pos file's rows, read by the core at once; None when
    the rows are not all alike and clean (the line-by-line reader then names the line at
    fault)."""
    try:
        table, linenos, dropped = _core.read_table(p, None, 0, "%", None, calendar)
    except _core.TableError:
        return None
    stamp = 3 if calendar else 2
    need = _pos_fields_needed(cols)
    if dropped or table.shape[1] < stamp + need:
        return None
    numbers = table[:, stamp:]
    if calendar:
        # Days since the GPS epoch, whole seconds of the day, microseconds: as
        # datetime_to_gps, from the integer parts, summed in its order.
        days = table[:, 0].astype(np.int64)
        secs = days * 86_400 + table[:, 1].astype(np.int64)
        if utc:
            since = np.array(
                [(d - GPS_EPOCH).days * 86_400 for d, _ in LEAP_SECONDS], dtype=np.int64
            )
            leaps = np.array([0, *(v for _, v in LEAP_SECONDS)], dtype=np.int64)
            secs = secs + leaps[np.searchsorted(since, secs, side="right")]
        weeks, rest = np.divmod(secs, int(WEEK_S))
        day, sec = np.divmod(rest, 86_400)
        tow = day * 86_400.0 + sec + table[:, 2] * 1e-6
    else:
        if not np.all(table[:, 0] == np.round(table[:, 0])):
            return None
        weeks = table[:, 0].astype(np.int64)
        tow = table[:, 1]
    values = np.full((table.shape[0], len(_POS_COLUMNS)), np.nan)
    for k, name in enumerate(_POS_COLUMNS):
        c = cols.get(name)
        if c is not None and c < numbers.shape[1]:
            values[:, k] = numbers[:, c]
    week0 = int(weeks[0])
    return tow + (weeks - week0) * WEEK_S, values, week0, linenos.astype(np.int64)


def _pos_rows_one_by_one(
    p: Path, data: list[tuple[int, list[str]]], cols: dict[str, int], utc: bool, need: int
) -> tuple[np.ndarray, np.ndarray, int | None]:
    times = np.empty(len(data))
    values = np.full((len(data), len(_POS_COLUMNS)), np.nan)
    week0: int | None = None
    for j, (lineno, f) in enumerate(data):
        if len(f) < 2 + need:
            raise FileFormatError(p, f"expected at least {2 + need} fields, found {len(f)}", lineno)
        try:
            if "/" in f[0]:
                stamp = dt.datetime.strptime(f"{f[0]} {f[1]}", "%Y/%m/%d %H:%M:%S.%f")
                if utc:
                    stamp += dt.timedelta(seconds=gps_minus_utc(stamp))
                week, tow = datetime_to_gps(stamp)
            else:
                week, tow = int(f[0]), float(f[1])
        except (ValueError, OverflowError):
            raise FileFormatError(p, f"bad time stamp {f[0]} {f[1]!r}", lineno) from None
        if not (0 <= week <= MAX_GPS_WEEK and 0.0 <= tow < WEEK_S):
            raise FileFormatError(p, f"time stamp {f[0]} {f[1]}: no GPS time 1980-2100", lineno)
        if week0 is None:
            week0 = week
        times[j] = tow + (week - week0) * WEEK_S
        for k, name in enumerate(_POS_COLUMNS):
            c = cols.get(name)
            if c is None or 2 + c >= len(f):
                continue
            try:
                values[j, k] = float(f[2 + c])
            except ValueError:
                raise FileFormatError(
                    p, f"not a number in column {name}: {f[2 + c]!r}", lineno
                ) from None
        if not np.all(np.isfinite(values[j, :3])):
            raise FileFormatError(p, "non-finite position", lineno)
    return times, values, week0


def _pos_solution(
    p: Path,
    linenos: np.ndarray,
    times: np.ndarray,
    values: np.ndarray,
    week0: int | None,
) -> GnssPositions:
    """The checked solution of a .pos file's rows."""
    if week0 is not None and not 0 <= week0 <= MAX_GPS_WEEK:
        raise FileFormatError(
            p, f"GPS week {week0}: no date between 1980 and 2100", int(linenos[0])
        )
    if week0 is not None:
        late = np.flatnonzero(times >= (MAX_GPS_WEEK + 1 - week0) * WEEK_S)
        if late.size:
            raise FileFormatError(p, "a time stamp after 2100", int(linenos[late[0]]))
    check_increasing(p, times, linenos)
    sd = values[:, 5:8]
    short = np.flatnonzero(np.any(np.isnan(sd), axis=1))
    if short.size == sd.shape[0]:
        raise FileFormatError(p, "missing sdn/sde/sdu columns: per-epoch sigmas are required")
    if short.size:  # a line cut short among whole ones
        raise FileFormatError(p, "missing sdn/sde/sdu values", int(linenos[short[0]]))
    bad = np.flatnonzero(np.any(sd <= 0, axis=1))
    if bad.size:
        raise FileFormatError(p, "standard deviation must be positive", int(linenos[bad[0]]))
    _check_lat_lon(p, values[:, 0], values[:, 1], linenos)
    inf = np.argwhere(np.isinf(values))
    if inf.size:
        r, c = (int(x) for x in inf[0])
        raise FileFormatError(p, f"non-finite value in column {_POS_COLUMNS[c]}", int(linenos[r]))
    q = values[:, _COL["q"]]
    flags = q[np.isfinite(q)]
    if np.any((flags != np.round(flags)) | (flags < 0) | (flags > 6)):
        r = int(np.flatnonzero(np.isfinite(q) & ((q != np.round(q)) | (q < 0) | (q > 6)))[0])
        raise FileFormatError(p, f"quality flag Q {q[r]:g}: RTKLIB's are 0-6", int(linenos[r]))
    ns_col = values[:, _COL["ns"]]
    if np.any(ns_col[np.isfinite(ns_col)] < 0):
        r = int(np.flatnonzero(ns_col < 0)[0])
        raise FileFormatError(p, "negative number of satellites", int(linenos[r]))

    def present(*names: str) -> np.ndarray | None:
        a = values[:, [_COL[n] for n in names]]
        return None if np.any(np.isnan(a)) else a

    # RTKLIB writes the off-diagonal terms as signed square roots of the covariances.
    off = present("sdne", "sdeu", "sdun")
    vel, vel_sd = present("vn", "ve", "vu"), present("sdvn", "sdve", "sdvu")
    if vel is not None and (vel_sd is None or np.any(vel_sd <= 0)):
        vel = vel_sd = None
    ns, ratio = present("ns"), present("ratio")
    return GnssPositions(
        time_s=times,
        lat_rad=values[:, 0] * DEG,
        lon_rad=values[:, 1] * DEG,
        height_m=values[:, 2],
        sd_neu_m=sd,
        week=week0,
        quality=None if np.any(np.isnan(q)) else q.astype(int),
        cov_neu_m2=None if off is None else np.sign(off) * off**2,
        vel_neu_mps=vel,
        vel_sd_neu_mps=vel_sd,
        satellites=None if ns is None else ns[:, 0],
        ratio=None if ratio is None else ratio[:, 0],
    )


#: RTKLIB solution quality flags.
Q_NAMES = {1: "fix", 2: "float", 3: "sbas", 4: "dgps", 5: "single", 6: "ppp"}


def select_quality(g: GnssPositions, max_q: int, source: object) -> GnssPositions:
    """The epochs whose RTKLIB Q flag is ``max_q`` or better (1 fix, 2 float, 3 sbas,
    4 dgps, 5 single, 6 ppp); all epochs when the solution has no Q flags."""
    if g.quality is None:
        return g
    keep = g.quality <= max_q
    if not np.any(keep):
        found = ", ".join(f"Q={q} ({Q_NAMES.get(int(q), '?')})" for q in np.unique(g.quality))
        raise FileFormatError(
            source,
            f"no epoch with Q <= {max_q} ({Q_NAMES.get(max_q, '?')} or better); found {found}",
        )
    return g.subset(keep)


def write_kfgins_gnss(path: str | os.PathLike[str], g: GnssPositions) -> None:
    """Writes the KF-GINS GNSS text format (std in north, east, down; down = up sigma)."""
    a = np.column_stack([g.time_s, g.lat_rad / DEG, g.lon_rad / DEG, g.height_m, g.sd_neu_m])
    with atomic_file(path) as tmp:
        np.savetxt(tmp, a, fmt="%.6f %.11f %.11f %.5f %.5f %.5f %.5f")


def read_kfgins_gnss(path: str | os.PathLike[str]) -> GnssPositions:
    """Reads the KF-GINS GNSS text format."""
    p = Path(path)
    rows = [
        (i, s)
        for i, s in enumerate(read_lines(p), start=1)
        if s.strip() and not s.lstrip().startswith(("#", "%"))
    ]
    if not rows:
        raise FileFormatError(p, "no GNSS epochs")
    a = parse_numeric_rows(p, rows, KFGINS_GNSS_COLUMNS)
    linenos = np.array([n for n, _ in rows])
    check_increasing(p, a[:, 0], linenos)
    bad = np.flatnonzero(np.any(a[:, 4:7] <= 0, axis=1))
    if bad.size:
        raise FileFormatError(p, "standard deviation must be positive", int(linenos[bad[0]]))
    _check_lat_lon(p, a[:, 1], a[:, 2], linenos)
    return GnssPositions(
        time_s=a[:, 0],
        lat_rad=a[:, 1] * DEG,
        lon_rad=a[:, 2] * DEG,
        height_m=a[:, 3],
        sd_neu_m=a[:, 4:7],
    )


def _check_lat_lon(p: Path, lat_deg: np.ndarray, lon_deg: np.ndarray, linenos: np.ndarray) -> None:
    bad = np.flatnonzero((np.abs(lat_deg) > 90) | (np.abs(lon_deg) > 360))
    if bad.size:
        i = int(bad[0])
        raise FileFormatError(
            p, f"latitude/longitude out of range ({lat_deg[i]}, {lon_deg[i]})", int(linenos[i])
        )


@dataclass(frozen=True)
class GnssTextLayout:
    """Layout of a generic GNSS position text file; columns count from 1."""

    time_column: int = 1
    lat_column: int = 2
    lon_column: int = 3
    height_column: int = 4
    #: Columns of the sigmas north, east, up (m); None: ``sd_neu_m`` for every epoch.
    sd_columns: tuple[int, int, int] | None = (5, 6, 7)
    sd_neu_m: tuple[float, float, float] = (0.02, 0.02, 0.05)
    #: "deg" or "rad".
    angle_unit: str = "deg"
    #: Field separator; None: runs of whitespace.
    delimiter: str | None = ","
    skip_lines: int = 0
    #: Seconds per unit of the time column.
    time_scale: float = 1.0


def read_text_gnss(path: str | os.PathLike[str], layout: GnssTextLayout) -> GnssPositions:
    """Reads a generic GNSS text file."""
    p = Path(path)
    cols = [layout.time_column, layout.lat_column, layout.lon_column, layout.height_column]
    if layout.sd_columns is not None:
        cols += list(layout.sd_columns)
    a, lines = read_laid_out_table(p, cols, layout.delimiter, layout.skip_lines)
    if layout.angle_unit not in ("deg", "rad"):
        raise FileFormatError(p, f"angle unit must be deg or rad, got {layout.angle_unit!r}")
    t = a[:, layout.time_column - 1] * layout.time_scale
    check_increasing(p, t, lines)
    scale = DEG if layout.angle_unit == "deg" else 1.0
    lat = a[:, layout.lat_column - 1] * scale
    lon = a[:, layout.lon_column - 1] * scale
    _check_lat_lon(p, lat / DEG, lon / DEG, lines)
    if layout.sd_columns is None:
        sd = np.tile(np.asarray(layout.sd_neu_m, dtype=float), (t.size, 1))
    else:
        sd = a[:, [c - 1 for c in layout.sd_columns]]
    bad = np.flatnonzero(np.any(sd <= 0, axis=1))
    if bad.size:
        raise FileFormatError(p, "standard deviation must be positive", int(lines[bad[0]]))
    return GnssPositions(
        time_s=t,
        lat_rad=lat,
        lon_rad=lon,
        height_m=a[:, layout.height_column - 1],
        sd_neu_m=sd,
        sd_from_file=layout.sd_columns is not None,
    )


#: A gap between GNSS epochs longer than this many nominal intervals is an outage.
OUTAGE_FACTOR = 2.5


def gnss_outages(times: np.ndarray) -> list[tuple[float, float]]:
    """Gaps between GNSS epochs longer than :data:`OUTAGE_FACTOR` nominal (median)
    intervals, as (start, end) times."""
    if times.size < 3:
        return []
    dt = np.diff(times)
    big = np.flatnonzero(dt > OUTAGE_FACTOR * float(np.median(dt)))
    return [(float(times[i]), float(times[i + 1])) for i in big]


def satellite_name(label: float) -> str:
    """A satellite's name (``G05``) from its label, as the core numbers satellites (the
    innovation table, the simulator's error truth): its system letter's code times 256
    plus its number."""
    v = int(label)
    return f"{chr(v // 256)}{v % 256:02d}"
