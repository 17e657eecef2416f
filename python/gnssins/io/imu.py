"""IMU records: the KF-GINS text format, generic delimited text, the gnssins binary format.

In memory a record is increments in the body frame (FRD) over the interval ending at
each time stamp: an (n, 7) array ``[t (GPS s), dtheta x y z (rad), dv x y z (m/s)]``.

* KF-GINS text: whitespace-separated, 7 columns, one sample per line.
* Generic text/CSV (:class:`ImuTextLayout`): any delimiter, header lines, the columns of
  time, gyro and accelerometer, rates (deg/s, rad/s; g, m/s^2) or increments (rad, deg;
  m/s), a time scale (e.g. ms), and the sensor axes as seen in the body frame (``"RFU"``:
  sensor x points right, y forward, z up), turned into FRD increments. A rate sample is
  taken as the mean rate over the interval ending at its time stamp (the first sample's
  interval is that to the second); stamps of a clock coarser than the sampling (a logger's
  ms tick at 166 Hz) are first regularized (:func:`steady_times`).
* gnssins binary (``.npz``, numpy's uncompressed zip of ``.npy`` arrays): ``time_s`` (n,),
  ``dtheta_rad`` (n, 3), ``dv_mps`` (n, 3) and ``format`` = ``"gnssins-imu-1"``; loads
  7.2 M samples in well under a second where text takes tens of seconds.
"""

from __future__ import annotations

import itertools
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gnssins import _core
from gnssins.errors import FileFormatError
from gnssins.io._util import atomic_file, check_increasing, read_laid_out_table, read_table
from gnssins.units import DEG, STANDARD_GRAVITY

IMU_COLUMNS = 7
NPZ_FORMAT = "gnssins-imu-1"
#: Time to 1 us, increments to 16 significant digits (lossless to 1e-15).
_KFGINS_FORMATS = ["f6"] + ["e15"] * 6


def write_kfgins_imu(path: str | os.PathLike[str], imu: np.ndarray) -> None:
    """Writes an (n, 7) IMU array in the KF-GINS text format (lossless to 1e-15)."""
    imu = np.ascontiguousarray(_check_imu_array(imu))
    with atomic_file(path) as tmp:
        _core.write_table(tmp, imu, _KFGINS_FORMATS)


def read_kfgins_imu(
    path: str | os.PathLike[str], report: list[str] | None = None, bridge_max_s: float = 0.0
) -> np.ndarray:
    """Reads a KF-GINS IMU text file into an (n, 7) array; blank lines and lines starting
    with ``#`` or ``%`` are skipped; short gaps are bridged (:func:`bridge_gaps`)."""
    data, lines = read_table(path, columns=IMU_COLUMNS, notes=report)
    return bridge_gaps(path, _checked_record(Path(path), data, lines), lines, report, bridge_max_s)


def _checked_record(p: Path, data: np.ndarray, lines: np.ndarray) -> np.ndarray:
    if data.shape[0] < 2:
        raise FileFormatError(p, f"needs at least 2 samples, found {data.shape[0]}")
    check_increasing(p, data[:, 0], lines)
    return data


#: The largest angle (rad) or velocity (m/s) increment of one sample: beyond it a value
#: is damage, not motion (and would overflow the checks' norms).
MAX_INCREMENT = 1e3
#: Longest gap bridged in an IMU record (missing samples); longer gaps are refused.
MAX_BRIDGED_SAMPLES = 5


def bridge_gaps(
    p: object,
    imu: np.ndarray,
    lines: np.ndarray | None = None,
    report: list[str] | None = None,
    bridge_max_s: float = 0.0,
) -> np.ndarray:
    """Fills gaps of up to :data:`MAX_BRIDGED_SAMPLES` missing samples (an interval above
    1.5 nominal ones), or as many as ``bridge_max_s`` holds (``[input] imu_bridge_max_s``:
    a record known to be quiet in its gaps), with samples at the nominal rate carrying the
    mean rate of the two neighbours, and says so in ``report`` (one line for all gaps:
    their count, the largest, the first); refuses longer gaps, naming the line (or the
    sample) after the gap."""
    t = imu[:, 0]
    nominal = nominal_interval(t)
    gaps = _intervals_above(t, 1.5 * nominal)
    if gaps.size == 0:
        return imu
    intervals = t[gaps + 1] - t[gaps]
    # (bounded before the cast: a damaged time stamp can make the ratio overflow)
    missing = np.rint(np.minimum(intervals / nominal, 1e12)).astype(np.int64) - 1
    worst = int(np.argmax(missing))
    most = max(MAX_BRIDGED_SAMPLES, int(bridge_max_s / nominal + 1e-9))
    if missing[worst] > most:
        k = int(gaps[worst]) + 1
        where = f"line {int(lines[k])}" if lines is not None else f"sample {k}"
        raise FileFormatError(
            p,
            f"gap of {intervals[worst]:.6g} s in the IMU record before {where} "
            f"({missing[worst]} samples missing, at most {most} are bridged; "
            "[input] imu_bridge_max_s bridges longer gaps)",
        )
    pieces = []
    start = 0
    for g, m in zip(gaps.tolist(), missing.tolist(), strict=True):
        pieces.append(imu[start : g + 1])
        before, after = imu[g], imu[g + 1]
        d_before = imu[g, 0] - imu[g - 1, 0] if g > 0 else nominal
        rate = 0.5 * (before[1:] / d_before + after[1:] / nominal)
        # The sample after the gap covers the nominal interval before it; the missing ones
        # share the rest evenly (a gap of 14.26 intervals: 13 samples 1.02 intervals
        # apart), so that every sample's increment spans its own interval.
        spacing = (after[0] - before[0] - nominal) / m
        fill = np.empty((m, IMU_COLUMNS))
        fill[:, 0] = before[0] + spacing * np.arange(1, m + 1)
        fill[:, 1:] = rate * spacing
        pieces.append(fill)
        start = g + 1
    if report is not None:
        first = float(imu[gaps[0], 0])
        report.append(
            f"{Path(str(p)).name}: bridged {gaps.size} gap{'s' if gaps.size > 1 else ''} of "
            f"up to {int(missing.max())} IMU samples ({int(missing.sum())} in all), the "
            f"first after t = {first:.6f} s"
        )
    pieces.append(imu[start:])
    return np.concatenate(pieces)


#: Intervals compared at a time by :func:`_intervals_above` (a 2 MB buffer).
_INTERVAL_CHUNK = 1 << 18


def _intervals_above(t: np.ndarray, limit: float) -> np.ndarray:
    """The indices ``i`` with ``t[i + 1] - t[i] > limit``, in chunks through one small
    buffer (a whole ``np.diff`` of a 2 h 1 kHz record is 58 MB of fresh memory)."""
    buf = np.empty(min(_INTERVAL_CHUNK, max(t.size - 1, 0)))
    found = []
    for a in range(0, t.size - 1, _INTERVAL_CHUNK):
        b = min(a + _INTERVAL_CHUNK, t.size - 1)
        d = np.subtract(t[a + 1 : b + 1], t[a:b], out=buf[: b - a])
        k = np.flatnonzero(d > limit)
        if k.size:
            found.append(k + a)
    return np.concatenate(found) if found else np.empty(0, dtype=np.intp)


#: Body-frame unit vector of each axis letter (F/B forward/back, R/L right/left, D/U).
_AXIS = {
    "F": (1.0, 0.0, 0.0),
    "B": (-1.0, 0.0, 0.0),
    "R": (0.0, 1.0, 0.0),
    "L": (0.0, -1.0, 0.0),
    "D": (0.0, 0.0, 1.0),
    "U": (0.0, 0.0, -1.0),
}
GYRO_UNITS = {
    "rad_per_s": (1.0, True),
    "deg_per_s": (DEG, True),
    "rad": (1.0, False),
    "deg": (DEG, False),
}
ACCEL_UNITS = {"mps2": (1.0, True), "g": (STANDARD_GRAVITY, True), "mps": (1.0, False)}


#: Intervals a median of a long record is taken over (evenly spread through it).
_MEDIAN_SAMPLES = 1 << 17


def spread_rows(n: int) -> np.ndarray:
    """Indices 1..n-1 of about :data:`_MEDIAN_SAMPLES` rows spread evenly through a record
    of ``n`` samples (all of them for a short one): a median over them describes the
    record as well as one over every sample, at a fraction of the cost."""
    return np.arange(1, n, max(1, (n - 1) // _MEDIAN_SAMPLES))


def nominal_interval(t: np.ndarray) -> float:
    """The record's nominal sample interval (s): the median interval, over the rows of
    :func:`spread_rows`."""
    k = spread_rows(t.shape[0])
    return float(np.median(t[k] - t[k - 1]))


def sample_intervals(t: np.ndarray) -> np.ndarray:
    """The interval (s) each sample covers: to the sample before, for the first sample
    the interval to the second (the core's convention)."""
    dt = np.diff(t)
    return np.concatenate([dt[:1], dt])


def axes_matrix(axes: str) -> np.ndarray:
    """``c_bs``: body (FRD) from sensor axes, for three letters naming where the sensor's
    x, y, z axes point in the body (``"FRD"``: identity; ``"RFU"``; ``"FLU"``)."""
    a = axes.upper()
    if len(a) != 3 or any(c not in _AXIS for c in a):
        raise ValueError(f"axes must be three of F B R L D U, got {axes!r}")
    c = np.array([_AXIS[ch] for ch in a]).T
    if abs(np.linalg.det(c) - 1.0) > 1e-9:
        raise ValueError(f"axes {axes!r} do not form a right-handed frame")
    return c


@dataclass(frozen=True)
class ImuTextLayout:
    """Layout of a generic IMU text file; columns are 1-based."""

    time_column: int = 1
    gyro_columns: tuple[int, int, int] = (2, 3, 4)
    accel_columns: tuple[int, int, int] = (5, 6, 7)
    gyro_unit: str = "rad_per_s"
    accel_unit: str = "mps2"
    #: Field separator; None: runs of whitespace.
    delimiter: str | None = ","
    skip_lines: int = 0
    #: Seconds per unit of the time column (0.001 for ms).
    time_scale: float = 1.0
    axes: str = "FRD"


#: The moving average that regularizes a steady sampler's stamps runs over this long (s),
#: at least STEADY_MIN_SAMPLES samples.
STEADY_WINDOW_S = 1.0
STEADY_MIN_SAMPLES = 5


def steady_times(t: np.ndarray) -> tuple[np.ndarray, float, float] | None:
    """The sample times of a steady sampler stamped by a clock coarser than its interval
    (a logger's ms tick at 166 Hz: intervals of 6 and 7 ms for 6.024 ms), regularized:
    where every stamp lies within one step of that clock (the resolution: the smallest
    difference of two intervals) of the centred moving average of its gap-free run over
    :data:`STEADY_WINDOW_S`, that average (exact for a steady clock and for a slowly
    changing rate, the rounding averaged down). With the RMS and largest scatter (s).
    None where the intervals are all one value (or differ by less than a thousandth of
    the interval), or the stamps scatter by more than the resolution explains (a logger's
    jitter, or a polled sensor's real sampling times: the stamps cannot tell which; the car
    of shared/data, 8-11 ms at 100 Hz, 1.47 ms from a steady clock at a 1 ms step): they
    are kept."""
    n = t.size
    d = np.diff(t)
    if n < 2 * STEADY_MIN_SAMPLES + 1:
        return None
    nominal = float(np.median(d))
    values = np.unique(np.round(d[d <= 1.5 * nominal], 9))
    # The clock's step; below a thousandth of the interval the stamps are exact enough.
    step = float(np.min(np.diff(values))) if values.size >= 2 else 0.0
    if step < 1e-3 * nominal:
        return None
    half = max(STEADY_MIN_SAMPLES, round(0.5 * STEADY_WINDOW_S / nominal))
    out = t.astype(float, copy=True)
    bounds = np.concatenate([[0], np.flatnonzero(d > 1.5 * nominal) + 1, [n]])
    for a, b in itertools.pairwise(bounds):
        m = int(b - a)
        if m < 2 * half + 1:
            continue
        x = t[a:b] - t[a]
        c = np.concatenate([[0.0], np.cumsum(x)])
        k = np.arange(m)
        # The centred window, shrunk symmetrically at the run's ends.
        w = np.minimum(np.minimum(k, m - 1 - k), half)
        out[a:b] = t[a] + (c[k + w + 1] - c[k - w]) / (2 * w + 1)
    r = t - out
    worst = float(np.max(np.abs(r)))
    if worst > step + 1e-9:
        return None
    return out, float(np.sqrt(np.mean(r**2))), worst


def read_text_imu(
    path: str | os.PathLike[str],
    layout: ImuTextLayout,
    report: list[str] | None = None,
    bridge_max_s: float = 0.0,
) -> np.ndarray:
    """Reads a generic IMU text file into FRD increments, (n, 7); short gaps are bridged
    (:func:`bridge_gaps`)."""
    p = Path(path)
    cols = (layout.time_column, *layout.gyro_columns, *layout.accel_columns)
    if layout.gyro_unit not in GYRO_UNITS or layout.accel_unit not in ACCEL_UNITS:
        raise FileFormatError(
            p,
            f"unknown unit {layout.gyro_unit!r} / {layout.accel_unit!r}: gyro one of "
            f"{', '.join(GYRO_UNITS)}, accelerometer one of {', '.join(ACCEL_UNITS)}",
        )
    raw, lines = read_laid_out_table(p, list(cols), layout.delimiter, layout.skip_lines, report)
    t = raw[:, layout.time_column - 1] * layout.time_scale
    if t.size < 2:
        raise FileFormatError(p, f"needs at least 2 samples, found {t.size}")
    check_increasing(p, t, lines)
    steady = steady_times(t)
    if steady is not None:
        t, rms, worst = steady
        if report is not None:
            report.append(
                f"{p.name}: sample times in steps coarser than a steady "
                f"{1.0 / float(np.median(np.diff(t))):.2f} Hz sampler ({rms * 1000:.2f} ms RMS, "
                f"{worst * 1000:.2f} max about it): regularized (their {STEADY_WINDOW_S:g} s "
                "moving average), so that a rate sample's interval is the sampler's, not the "
                "clock's step"
            )
    dt = sample_intervals(t)
    # A rate sample after a gap stands for its own nominal interval, not for the gap.
    nominal = float(np.median(dt))
    dt = np.where(dt > 1.5 * nominal, nominal, dt)
    c_bs = axes_matrix(layout.axes)
    out = np.empty((t.size, IMU_COLUMNS))
    out[:, 0] = t
    for (scale, is_rate), idx, dst in (
        (GYRO_UNITS[layout.gyro_unit], layout.gyro_columns, slice(1, 4)),
        (ACCEL_UNITS[layout.accel_unit], layout.accel_columns, slice(4, 7)),
    ):
        v = raw[:, [i - 1 for i in idx]] * scale
        if is_rate:
            v *= dt[:, None]
        out[:, dst] = v @ c_bs.T
    return bridge_gaps(p, out, lines, report, bridge_max_s)


def mounting_matrix(
    rpy_deg: tuple[float, float, float], misalignment_deg: tuple[float, float, float] = (0, 0, 0)
) -> np.ndarray:
    """``c_bs``: vehicle body from sensor axes for a sensor mounted at roll, pitch, yaw
    ``rpy_deg`` (ZYX, the sensor's attitude in the body frame) with a further small
    ``misalignment_deg`` (ZYX) of the nominally mounted sensor, about the vehicle's axes:
    ``c_bs = R(mis) R(rpy)``. The order matters for a turned-over sensor: under the
    180/0/180 mounting of the car recording a yaw misalignment about the sensor's own
    (upside-down) z axis would be the opposite yaw in the vehicle; the car's data (the
    IMU's forward and lateral specific force against the GNSS along- and cross-track
    accelerations) fix the vehicle-axes reading: the other order leaves the IMU 2 x 5.35
    deg off the track."""
    r = _core.dcm_from_euler(*np.radians(rpy_deg))
    m = _core.dcm_from_euler(*np.radians(misalignment_deg))
    return m @ r


def apply_mounting(imu: np.ndarray, c_bs: np.ndarray, in_place: bool = False) -> np.ndarray:
    """The increments of an (n, 7) sensor record in the vehicle body frame (a constant
    rotation turns increments exactly), in a copy or (``in_place``) in ``imu`` itself;
    turned in pieces, so no temporary of the record's size is made."""
    out = imu if in_place else np.array(imu, dtype=float, copy=True)
    step = 1 << 18
    for start in range(0, out.shape[0], step):
        part = out[start : start + step]
        part[:, 1:4] = part[:, 1:4] @ c_bs.T
        part[:, 4:7] = part[:, 4:7] @ c_bs.T
    return out


def plausibility(imu: np.ndarray) -> str | None:
    """Why an (n, 7) increment record cannot be in the units it claims, or None: the
    median specific force of any vehicle is near g, and its median rate far below
    1 rad/s — values in g, degrees or rates where increments are expected fail these."""
    if imu.shape[0] < 2:
        return None
    k = spread_rows(imu.shape[0])
    rows, dt_k = imu[k], imu[k, 0] - imu[k - 1, 0]
    f = np.median(np.linalg.norm(rows[:, 4:7], axis=1) / dt_k)
    w = np.median(np.linalg.norm(rows[:, 1:4], axis=1) / dt_k)
    if not 3.0 <= f <= 30.0:
        return (
            f"median specific force {f:.4g} m/s^2 is not near gravity (9.8): wrong "
            "accelerometer unit (g, rates, increments?)"
        )
    if w > 1.0:
        return (
            f"median angular rate {w:.4g} rad/s ({w / DEG:.4g} deg/s) is implausible: "
            "degrees given where radians are expected?"
        )
    # At rest (steady specific force over the first second) no gyro reads 0.1 rad/s.
    head = slice(0, max(2, round(1.0 / float(np.median(dt_k)))))
    dt = sample_intervals(imu[head, 0])
    f_head = imu[head, 4:7] / dt[head, None]
    w_head = np.median(np.linalg.norm(imu[head, 1:4], axis=1) / dt[head])
    if np.max(np.std(f_head, axis=0)) < 0.05 and w_head > 0.1:
        return (
            f"angular rate {w_head:.4g} rad/s ({w_head / DEG:.4g} deg/s) while the record "
            "starts at rest: degrees given where radians are expected?"
        )
    return None


def write_npz_imu(path: str | os.PathLike[str], imu: np.ndarray) -> None:
    """Writes an (n, 7) IMU array in the gnssins binary format."""
    imu = _check_imu_array(imu)
    with atomic_file(path) as tmp, open(tmp, "wb") as f:
        np.savez(
            f,
            format=np.array(NPZ_FORMAT),
            time_s=imu[:, 0],
            dtheta_rad=imu[:, 1:4],
            dv_mps=imu[:, 4:7],
        )


#: Rows copied per step when an .npz member is read into the record.
_NPZ_CHUNK_ROWS = 1 << 18


@dataclass
class _MemberCheck:
    """What the piecewise read of an .npz member found: the first sample with a
    non-finite value, and (for the time member) the first whose time does not increase."""

    non_finite: int | None = None
    not_increasing: int | None = None


def _npz_header(f: Any) -> tuple[tuple[int, ...], bool, np.dtype[Any]]:
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(f)
    return np.lib.format.read_array_header_2_0(f)


def _npz_member_into(
    z: zipfile.ZipFile, name: str, out: np.ndarray, time: bool = False
) -> _MemberCheck:
    """Reads the .npy member ``name`` of ``z`` piece by piece into ``out`` (a view of
    the record's columns), checking each piece while it is in cache: finite values, and
    for the ``time`` member increasing times. Nothing of the size of the member is
    allocated besides ``out``."""
    found = _MemberCheck()
    with z.open(name + ".npy") as f:
        shape, fortran, dtype = _npz_header(f)
        if dtype.hasobject or dtype.kind not in "fiu":
            raise ValueError(f"{name}: expected a numeric array, found {dtype}")
        if fortran or dtype.kind != "f":
            # Rare layouts (column-major, integers): the member whole, then checked.
            with z.open(name + ".npy") as whole:
                out[...] = np.lib.format.read_array(whole, allow_pickle=False).reshape(out.shape)
            values = out.reshape(out.shape[0], -1)
            bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
            found.non_finite = int(bad[0]) if bad.size else None
            if time:
                back = np.flatnonzero(np.diff(values[:, 0], prepend=-np.inf) <= 0)
                found.not_increasing = int(back[0]) if back.size else None
            return found
        rows = shape[0]
        width = int(np.prod(shape[1:], dtype=np.int64)) if len(shape) > 1 else 1
        buf = np.empty((min(_NPZ_CHUNK_ROWS, max(rows, 1)), width), dtype=dtype)
        flat = out.reshape(rows, -1) if out.ndim > 1 else out.reshape(rows, 1)
        last = -np.inf
        for start in range(0, rows, _NPZ_CHUNK_ROWS):
            m = min(_NPZ_CHUNK_ROWS, rows - start)
            chunk = buf[:m]
            view = memoryview(chunk).cast("B")
            got = 0
            while got < view.nbytes:
                k = f.readinto(view[got:])
                if not k:
                    raise EOFError(f"{name}: {rows} rows announced, the data ends early")
                got += k
            if found.non_finite is None and not np.isfinite(chunk).all():
                found.non_finite = start + int(np.flatnonzero(~np.isfinite(chunk).all(axis=1))[0])
            if time and found.not_increasing is None:
                t = chunk[:, 0]
                back = np.flatnonzero(np.diff(t, prepend=last) <= 0)
                if back.size:
                    found.not_increasing = start + int(back[0])
                last = t[-1]
            flat[start : start + m] = chunk
    return found


#: The record's members in the .npz and the columns they fill.
_NPZ_MEMBERS = ("time_s", "dtheta_rad", "dv_mps")
_NPZ_COLUMNS = ((0, 1), (1, 3), (4, 3))


#: A member's .npy header as read: shape, Fortran order, dtype, and where the array
#: starts among the member's bytes.
_Header = tuple[tuple[int, ...], bool, np.dtype[Any], int]


def _npz_headers(z: zipfile.ZipFile) -> dict[str, _Header]:
    """The .npy headers of the record's members, each read once."""
    out = {}
    for name in _NPZ_MEMBERS:
        with z.open(name + ".npy") as f:
            out[name] = (*_npz_header(f), f.tell())
    return out


def _stored_members(
    p: Path, z: zipfile.ZipFile, headers: dict[str, _Header]
) -> list[tuple[int, int, int, int, int, int, bool]] | None:
    """Where the core finds each member for :func:`gnssins._core.fill_npz_columns`: the
    members as ``np.savez`` writes them (stored, little-endian float64, C order); None
    when any is not (compressed, another dtype: the piecewise Python read takes those)."""
    out = []
    with open(p, "rb") as raw:
        for name, (column, width) in zip(_NPZ_MEMBERS, _NPZ_COLUMNS, strict=True):
            info = z.getinfo(name + ".npy")
            _, fortran, dtype, array_offset = headers[name]
            if info.compress_type != zipfile.ZIP_STORED or fortran or dtype != np.dtype("<f8"):
                return None
            # The member's bytes follow its local header (30 bytes, name, extra field).
            raw.seek(info.header_offset)
            local = raw.read(30)
            if len(local) < 30 or local[:4] != b"PK\x03\x04":
                raise zipfile.BadZipFile(f"no local header of {name}.npy")
            start = info.header_offset + 30 + int.from_bytes(local[26:28], "little")
            start += int.from_bytes(local[28:30], "little")
            out.append((start, info.file_size, info.CRC, array_offset, column, width, column == 0))
    return out


def read_npz_imu(path: str | os.PathLike[str]) -> np.ndarray:
    """Reads the gnssins binary IMU format into an (n, 7) array, each member copied
    straight into its columns in pieces, each piece checked as it passes (no whole-member
    temporaries: the record is the only allocation of its size): by the core for members
    as ``np.savez`` stores them (their CRC-32 checked too), else piecewise in Python."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such file")
    try:
        with zipfile.ZipFile(p) as z:
            names = {n.removesuffix(".npy") for n in z.namelist()}
            if "format" not in names:
                raise FileFormatError(p, f"not a {NPZ_FORMAT} file (missing or wrong 'format')")
            with np.load(p, allow_pickle=False) as small:
                if str(small["format"]) != NPZ_FORMAT:
                    raise FileFormatError(p, f"not a {NPZ_FORMAT} file (missing or wrong 'format')")
            for key in _NPZ_MEMBERS:
                if key not in names:
                    raise FileFormatError(p, f"missing array {key!r}")
            headers = _npz_headers(z)
            t, dth, dv = (headers[k][0] for k in _NPZ_MEMBERS)
            n = t[0] if len(t) == 1 else -1
            if n < 0 or dth != (n, 3) or dv != (n, 3):
                raise FileFormatError(p, f"inconsistent shapes: time {t}, dtheta {dth}, dv {dv}")
            imu = np.empty((n, 7))
            stored = _stored_members(p, z, headers)
            if stored is not None:
                bad_crc, non_finite, back = _core.fill_npz_columns(p, imu, stored)
                if bad_crc >= 0:
                    raise zipfile.BadZipFile(f"bad CRC-32 of {_NPZ_MEMBERS[bad_crc]}.npy")
                checks = [
                    _MemberCheck(
                        non_finite if non_finite >= 0 else None, back if back >= 0 else None
                    )
                ]
            else:
                checks = [
                    _npz_member_into(z, "time_s", imu[:, 0], time=True),
                    _npz_member_into(z, "dtheta_rad", imu[:, 1:4]),
                    _npz_member_into(z, "dv_mps", imu[:, 4:7]),
                ]
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError) as e:
        what = "truncated or damaged .npz file" if _looks_like_zip(p) else "not a numpy .npz file"
        raise FileFormatError(p, f"{what} ({e})") from None
    bad = [c.non_finite for c in checks if c.non_finite is not None]
    if bad:
        raise FileFormatError(p, f"non-finite value in sample {min(bad)}")
    if n < 2:
        raise FileFormatError(p, f"needs at least 2 samples, found {n}")
    if checks[0].not_increasing is not None:
        raise FileFormatError(p, f"time does not increase at sample {checks[0].not_increasing}")
    return imu


def _looks_like_zip(p: Path) -> bool:
    """A zip file by its first bytes (a truncated one has no readable directory)."""
    if not p.is_file():
        return False
    with open(p, "rb") as f:
        return f.read(4) == b"PK\x03\x04"


def read_imu(
    path: str | os.PathLike[str],
    fmt: str = "auto",
    layout: ImuTextLayout | None = None,
    report: list[str] | None = None,
    bridge_max_s: float = 0.0,
) -> np.ndarray:
    """Reads an IMU file: ``fmt`` "npz", "kfgins", "text" (with ``layout``) or "auto"
    (binary by content, else KF-GINS text). Bridges short gaps (listed in ``report``; up
    to ``bridge_max_s`` as :func:`bridge_gaps` says),
    refuses long ones and records whose magnitudes do not fit their units
    (:func:`plausibility`)."""
    p = Path(path)
    if fmt == "auto":
        fmt = "npz" if _looks_like_zip(p) else "kfgins"
    if fmt == "npz":
        imu = bridge_gaps(p, read_npz_imu(p), None, report, bridge_max_s)
    elif fmt == "kfgins":
        imu = read_kfgins_imu(p, report, bridge_max_s)
    elif fmt == "text":
        imu = read_text_imu(p, layout or ImuTextLayout(), report, bridge_max_s)
    else:
        raise FileFormatError(p, f"unknown IMU format {fmt!r} (auto, npz, kfgins, text)")
    big = np.flatnonzero(np.any(np.abs(imu[:, 1:7]) > MAX_INCREMENT, axis=1))
    if big.size:
        k = int(big[0])
        v = float(np.max(np.abs(imu[k, 1:7])))
        raise FileFormatError(
            p,
            f"sample {k + 1}: an increment of {v:.4g} is no IMU's (at most {MAX_INCREMENT:g} "
            "rad or m/s in one sample)",
        )
    why = plausibility(imu)
    if why is not None:
        raise FileFormatError(p, why)
    return imu


def _check_imu_array(imu: np.ndarray) -> np.ndarray:
    a = np.asarray(imu, dtype=float)
    if a.ndim != 2 or a.shape[1] != IMU_COLUMNS:
        raise ValueError(f"IMU array must have shape (n, 7), got {a.shape}")
    return a
