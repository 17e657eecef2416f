"""The one input path of ``process``, ``tune``, ``batch`` and ``imu-noise`` (one IMU
file, :func:`read_imu_file`): the files a configuration names, read by the reader
registered for their format, into a :class:`Recording` in the sensor's own axes and
time; :func:`vehicle_imu` then applies the mounting and the time offset.

A new input format is a reader function (in its own module under :mod:`gnssins.io`) plus
one line in :data:`IMU_READERS` or :data:`GNSS_READERS` (and its name in the config's
``imu_format`` / ``gnss_format`` choices).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gnssins.config import ProcessConfig
from gnssins.errors import FileFormatError, InputError
from gnssins.io._util import parse_numeric_rows, read_laid_out_table, read_lines
from gnssins.io.gnss import (
    GnssPositions,
    read_kfgins_gnss,
    read_rtklib_pos,
    read_text_gnss,
    select_quality,
)
from gnssins.io.imu import apply_mounting, mounting_matrix, read_imu
from gnssins.units import DEG


@dataclass
class ReadContext:
    """What a reader gets besides its file: the configuration, the notes to add to, and a
    cache shared by the readers of one recording (the UMN file holds IMU and GNSS)."""

    config: ProcessConfig
    notes: list[str]
    cache: dict[str, Any] = field(default_factory=dict)


def _umn(path: Path, ctx: ReadContext) -> Any:
    from gnssins.io.umn import read_umn_mat

    key = f"umn:{path}"
    if key not in ctx.cache:
        i = ctx.config.input
        assert i is not None
        flight = read_umn_mat(path, i.gnss_sd_neu_m, i.gnss_vel_sd_neu_mps)
        ctx.notes.append(
            f"{path.name}: flight-computer clock to GPS time over {len(flight.gnss.time_s)} "
            f"fixes, rate {flight.clock[1] - 1.0:+.2e}, residual {flight.clock_rms_s * 1000:.0f} "
            f"ms RMS ({flight.clock_max_s * 1000:.0f} max)"
        )
        ctx.cache[key] = flight
    return ctx.cache[key]


def _imu_file(fmt: str) -> Callable[[Path, ReadContext], np.ndarray]:
    def read(path: Path, ctx: ReadContext) -> np.ndarray:
        i = ctx.config.input
        bridge = i.imu_bridge_max_s if i is not None else 0.0
        return read_imu(path, fmt, ctx.config.imu_text.layout(), ctx.notes, bridge)

    return read


def _gnss_auto(path: Path, ctx: ReadContext) -> GnssPositions:
    fmt = "rtklib" if path.suffix.lower() == ".pos" else "kfgins"
    if fmt == "kfgins" and path.is_file():
        head = path.read_text(encoding="utf-8", errors="replace")[:2000]
        if head.lstrip().startswith("%"):
            fmt = "rtklib"
    return GNSS_READERS[fmt](path, ctx)


#: IMU format name -> reader of the (n, 7) record in sensor axes.
IMU_READERS: dict[str, Callable[[Path, ReadContext], np.ndarray]] = {
    "auto": _imu_file("auto"),
    "npz": _imu_file("npz"),
    "kfgins": _imu_file("kfgins"),
    "text": _imu_file("text"),
    "umn_mat": lambda p, ctx: _umn(p, ctx).imu.copy(),
}
#: GNSS format name -> reader of the position solution.
GNSS_READERS: dict[str, Callable[[Path, ReadContext], GnssPositions]] = {
    "auto": _gnss_auto,
    "rtklib": lambda p, ctx: read_rtklib_pos(p),
    "kfgins": lambda p, ctx: read_kfgins_gnss(p),
    "text": lambda p, ctx: read_text_gnss(p, ctx.config.gnss_text.layout()),
    "umn_mat": lambda p, ctx: _umn(p, ctx).gnss,
}
#: The format whose one file holds both IMU and GNSS (its readers share a cache).
_SHARED_FILE = "umn_mat"
#: The IMU formats read from a file of their own (``gnssins imu-noise``'s choices).
STANDALONE_IMU_FORMATS = tuple(k for k in IMU_READERS if k != _SHARED_FILE)
#: Formats whose positions carry an RTKLIB quality flag to select on.
_QUALITY_FORMATS = ("auto", "rtklib", "kfgins", "text")


@dataclass
class Recording:
    """The inputs of one run: the IMU record in the sensor's axes and time (after a time
    tag, before mounting and time offset), the GNSS solution (quality-selected),
    optional GNSS velocities (k, 7), dual-antenna headings (j, 3) and barometric heights
    (b, 3), and the notes of the readers."""

    base: Path
    imu_path: Path
    #: None for a run without GNSS positions (from a known start point).
    gnss_path: Path | None
    imu: np.ndarray
    gnss: GnssPositions
    gnss_velocity: np.ndarray | None
    heading: np.ndarray | None
    notes: list[str]
    #: Barometric heights (k, 3): time, height (m), sd (m).
    baro: np.ndarray | None = None
    #: Tight coupling: the rover's RINEX 3 observations and the navigation files
    #: (:func:`gnssins.gnss.raw.tight_files`), for ``tune``'s passes.
    ranges_files: tuple[Path, list[Path]] | None = None


def read_recording(
    cfg: ProcessConfig, config_path: Path, notes: list[str] | None = None
) -> Recording:
    """Reads every input the configuration at ``config_path`` names (paths relative to
    it), through the registered readers."""
    if cfg.input is None:
        raise FileFormatError(config_path, "[input]: missing (imu and gnss files)")
    i = cfg.input
    base = config_path.resolve().parent
    ctx = ReadContext(cfg, notes if notes is not None else [])
    if not i.gnss:
        if cfg.alignment.start_lat_lon_deg_height_m is None:
            raise FileFormatError(
                config_path, "[input] gnss: not set (with [gnss_raw], process and tune make it)"
            )
        # No GNSS positions: the run starts from the known point.
        return _without_gnss(cfg, base, _read_imu(base / i.imu, base, ctx), ctx)
    imu_path, gnss_path = base / i.imu, base / i.gnss
    if _SHARED_FILE in (i.imu_format, i.gnss_format):
        imu = _read_imu(imu_path, base, ctx)
        gnss = GNSS_READERS[i.gnss_format](gnss_path, ctx)
    else:
        # Two files: the GNSS solution is read on a second thread while the IMU record
        # is (both readers spend their time in NumPy and the core, outside the GIL). Its
        # notes follow the IMU's, as when read one after the other; an IMU error is
        # raised first.
        gnss_ctx = ReadContext(cfg, [])
        with ThreadPoolExecutor(1) as pool:
            pending = pool.submit(GNSS_READERS[i.gnss_format], gnss_path, gnss_ctx)
            imu = _read_imu(imu_path, base, ctx)
            gnss = pending.result()
        ctx.notes.extend(gnss_ctx.notes)
    if i.gnss_format in _QUALITY_FORMATS:
        gnss = select_quality(gnss, i.gnss_max_q, gnss_path)
    vel = read_gnss_velocity(base / i.gnss_velocity) if i.gnss_velocity else None
    if vel is None and i.use_gnss_velocity:
        vel = gnss_velocity_from(gnss)
        if vel is None:
            raise FileFormatError(
                gnss_path, "use_gnss_velocity: the solution has no velocity columns"
            )
    heading, baro = _other_aiding(cfg, base, ctx)
    return Recording(base, imu_path, gnss_path, imu, gnss, vel, heading, ctx.notes, baro)


def _other_aiding(
    cfg: ProcessConfig, base: Path, ctx: ReadContext
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The dual-antenna headings and barometric heights the config names, or None."""
    i = cfg.input
    assert i is not None
    heading = read_heading(base / i.heading, i.heading_offset_deg) if i.heading else None
    baro = read_baro_file(base / i.baro, cfg, ctx.notes) if i.baro else None
    return heading, baro


def _without_gnss(cfg: ProcessConfig, base: Path, imu: np.ndarray, ctx: ReadContext) -> Recording:
    """The inputs of a run without GNSS positions: the IMU, the other aiding, an empty
    solution."""
    i = cfg.input
    assert i is not None
    if i.use_gnss_velocity:
        raise InputError("[input] use_gnss_velocity: there is no GNSS solution ([input] gnss)")
    vel = read_gnss_velocity(base / i.gnss_velocity) if i.gnss_velocity else None
    heading, baro = _other_aiding(cfg, base, ctx)
    return Recording(
        base, base / i.imu, None, imu, GnssPositions.empty(), vel, heading, ctx.notes, baro
    )


def read_baro_file(path: Path, cfg: ProcessConfig, notes: list[str]) -> np.ndarray:
    """The barometer file laid out as ``[baro]``: (k, 3) time, height (m), sd (m); a note
    says what its values were."""
    from gnssins.io.baro import read_baro

    b = cfg.baro
    a, quantity = read_baro(
        path,
        delimiter=b.reader_delimiter(),
        skip_lines=b.skip_lines,
        time_column=b.time_column,
        time_scale_s=b.time_scale_s,
        value_column=b.value_column,
        sd_column=b.sd_column,
        sd=b.sd,
        quantity=b.quantity,
        pressure_unit=b.pressure_unit,
    )
    what = "pressures (standard atmosphere)" if quantity == "pressure" else "heights"
    notes.append(f"{path.name}: {len(a)} barometric {what}, median sd {np.median(a[:, 2]):.2f} m")
    return a


def read_imu_file(path: Path, fmt: str, cfg: ProcessConfig | None = None) -> np.ndarray:
    """One IMU file through the reader registered for ``fmt`` (one of
    :data:`STANDALONE_IMU_FORMATS`), without a recording: ``gnssins imu-noise``'s static
    record. ``cfg`` gives the ``[imu_text]`` layout of a text file."""
    if fmt not in STANDALONE_IMU_FORMATS:
        raise InputError(f"IMU format {fmt!r}: one of {', '.join(STANDALONE_IMU_FORMATS)}")
    return IMU_READERS[fmt](Path(path), ReadContext(cfg or ProcessConfig(), []))


def _read_imu(imu_path: Path, base: Path, ctx: ReadContext) -> np.ndarray:
    """The IMU record through its reader, with the time tag applied."""
    i = ctx.config.input
    assert i is not None
    imu = IMU_READERS[i.imu_format](imu_path, ctx)
    if i.imu_timetag:
        imu[:, 0] = tick_times(imu_path, base / i.imu_timetag, ctx.config, imu[:, 0], ctx.notes)
    return imu


def vehicle_imu(
    imu: np.ndarray,
    rpy_deg: tuple[float, float, float],
    misalignment_deg: tuple[float, float, float],
    time_offset_s: float,
    copy: bool = True,
) -> np.ndarray:
    """The sensor record in the vehicle body frame and GPS time: the mounting rotation
    applied and ``time_offset_s`` added, in a copy (``copy``) or in ``imu`` itself (for a
    record read for this run alone: no second copy of its size)."""
    out = imu.copy() if copy else imu
    if any(rpy_deg) or any(misalignment_deg):
        apply_mounting(out, mounting_matrix(rpy_deg, misalignment_deg), in_place=True)
    if time_offset_s:
        out[:, 0] += time_offset_s
    return out


def gnss_velocity_from(g: GnssPositions) -> np.ndarray | None:
    """The GNSS velocities of a solution that has them, (k, 7): time, vn, ve, vd,
    sd north, east, down (m/s)."""
    if g.vel_neu_mps is None or g.vel_sd_neu_mps is None:
        return None
    v, sd = g.vel_neu_mps, g.vel_sd_neu_mps
    return np.column_stack([g.time_s, v[:, 0], v[:, 1], -v[:, 2], sd])


def read_gnss_velocity(path: str | Path) -> np.ndarray:
    """Reads GNSS velocities: t, vn, ve, vd (m/s), sd n, e, d (m/s) per line."""
    rows = [(i, s) for i, s in enumerate(read_lines(path), 1) if s.strip() and s[0] not in "#%"]
    a = parse_numeric_rows(path, rows, 7)
    if np.any(a[:, 4:7] <= 0):
        line = rows[int(np.flatnonzero(np.any(a[:, 4:7] <= 0, axis=1))[0])][0]
        raise FileFormatError(path, "standard deviation must be positive", line)
    return a


def read_heading(path: str | Path, offset_deg: float = 0.0) -> np.ndarray:
    """Reads dual-antenna headings: t (GPS s), heading (deg), sd (deg) per line; returns
    (k, 3) time, body heading (rad, the baseline azimuth minus ``offset_deg``), sd (rad)."""
    rows = [(i, s) for i, s in enumerate(read_lines(path), 1) if s.strip() and s[0] not in "#%"]
    a = parse_numeric_rows(path, rows, 3)
    bad = np.flatnonzero(a[:, 2] <= 0)
    if bad.size:
        raise FileFormatError(path, "standard deviation must be positive", rows[int(bad[0])][0])
    back = np.flatnonzero(np.diff(a[:, 0]) <= 0)
    if back.size:
        raise FileFormatError(path, "time does not increase", rows[int(back[0]) + 1][0])
    return np.column_stack([a[:, 0], (a[:, 1] - offset_deg) * DEG, a[:, 2] * DEG])


def tick_times(
    imu_path: Path, tag_path: Path, cfg: ProcessConfig, ticks_s: np.ndarray, notes: list[str]
) -> np.ndarray:
    """GPS time of IMU samples whose time column is a tick counter (in s after the
    column's ``time_scale_s``), through the RTKLIB time-tag file (:mod:`gnssins.io.timetag`)."""
    from gnssins.io.timetag import fit_ticks, read_timetag

    if cfg.input is None or cfg.input.imu_format != "text":
        raise FileFormatError(tag_path, "imu_timetag: needs imu_format = 'text' (a tick column)")
    tag = read_timetag(tag_path)
    t = cfg.imu_text
    a, lines = read_laid_out_table(imu_path, [t.time_column], t.reader_delimiter(), t.skip_lines)
    fit = fit_ticks(tag, imu_path, lines, a[:, t.time_column - 1] * t.time_scale_s * 1000.0)
    crlf = ", CRLF positions" if fit.crlf else ""
    notes.append(
        f"{tag_path.name}: IMU ticks to GPS time, clock rate {fit.c1 - 1.0:+.2e}, logging "
        f"jitter {fit.rms_ms:.1f} ms RMS ({fit.max_ms:.1f} max){crlf}"
    )
    return fit(ticks_s * 1000.0)


__all__ = [
    "GNSS_READERS",
    "IMU_READERS",
    "STANDALONE_IMU_FORMATS",
    "ReadContext",
    "Recording",
    "read_imu_file",
    "read_recording",
    "vehicle_imu",
]
