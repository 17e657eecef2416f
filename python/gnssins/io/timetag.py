"""RTKLIB time-tag files (``FILE.tag`` next to a logged ``FILE``): GPS time for the lines of
a log whose own time column is a receiver or sensor tick counter.

RTKLIB's stream logger writes, besides the data file, a tag file (RTKLIB ``stream.c``,
demo5 layout, little-endian):

* a 64-byte header: the text ``TIMETAG RTKLIB <version>`` padded with NULs, whose last
  4 bytes are the logger's tick (uint32, ms) at the start of the file;
* the start time as RTKLIB's ``gtime_t`` in GPST: uint32 seconds since 1970-01-01 and
  a float64 fraction;
* then one record per write: uint32 milliseconds since the start, uint32 byte position
  of the data file after the write.

So every record says: by GPS time ``start + ms / 1000`` the log held this many bytes.
The lines complete at a record's byte position were logged by then; the last of them
carries the sensor's tick. Over all records, GPS time minus sensor tick is the logging
latency plus a clock offset and drift: a straight-line fit of the record times against
the ticks (least squares) gives GPS time for every tick,
``t = start + (c0 + c1 tick) / 1000``. The latency (a few ms of jitter here) stays in
``c0`` and is what ``[imu_mounting] time_offset_s`` corrects.

Logs written on Windows and converted to LF line ends afterwards are recognised: the
byte positions then count one more byte per line (CRLF); both counts are fitted and the
one whose records fit the ticks is taken (the other drifts by a byte a line). The last
line may lack its line end, and a partial last line may have been cut off (the tag then
counts up to one line more than the file holds).
"""

from __future__ import annotations

import datetime as dt
import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gnssins.errors import FileFormatError
from gnssins.io.gnss import datetime_to_gps

HEADER_LEN = 64
MAGIC = b"TIMETAG RTKLIB"
_UNIX = dt.datetime(1970, 1, 1)
#: 1980-01-06 in seconds since 1970.
GPS_START_UNIX_S = 315_964_800
#: A fit of the ticks to the tag's GPS times is that of a wrong tag, or of a wrong tick
#: unit, beyond these: a clock rate off by more than 1 % (crystals are off by ppm), or
#: records scattered about the fitted clock by more than a second RMS (logging jitter
#: is milliseconds).
MAX_CLOCK_RATE = 0.01
MAX_JITTER_MS = 1000.0


@dataclass(frozen=True)
class TimeTag:
    """A parsed tag file."""

    #: Version text of the header (e.g. "demo5").
    version: str
    #: GPS week and seconds of week at the start of the log.
    week: int
    start_tow_s: float
    #: Logger tick (ms) at the start.
    tick_start_ms: int
    #: Per write: ms since the start, byte position of the data file after it.
    ms: np.ndarray
    fpos: np.ndarray
    #: The tag file (for messages about it).
    path: Path | None = None

    def time_of(self, ms: np.ndarray) -> np.ndarray:
        """GPS seconds of week of records at these ms since the start."""
        return self.start_tow_s + np.asarray(ms, dtype=float) / 1000.0


def read_timetag(path: str | os.PathLike[str]) -> TimeTag:
    """Reads a tag file; refuses anything else with the file named."""
    p = Path(path)
    try:
        b = p.read_bytes()
    except FileNotFoundError:
        raise FileFormatError(p, "no such file") from None
    if len(b) < HEADER_LEN + 12 or not b.startswith(MAGIC):
        raise FileFormatError(p, "not an RTKLIB time-tag file (no 'TIMETAG RTKLIB' header)")
    head = b[:HEADER_LEN]
    version = head[len(MAGIC) : HEADER_LEN - 4].split(b"\0", 1)[0].decode("ascii", "replace")
    version = version.strip()
    (tick_start,) = struct.unpack("<I", head[HEADER_LEN - 4 :])
    seconds, fraction = struct.unpack("<Id", b[HEADER_LEN : HEADER_LEN + 12])
    if not 0.0 <= fraction < 1.0:
        raise FileFormatError(
            p, f"start time fraction {fraction!r} (bytes 68-75) is not within [0, 1) s"
        )
    if seconds < GPS_START_UNIX_S:
        raise FileFormatError(p, f"start time {seconds} s since 1970 is before GPS time began")
    body = b[HEADER_LEN + 12 :]
    if len(body) % 8:
        raise FileFormatError(p, f"truncated: {len(body)} bytes of records, not a multiple of 8")
    rec = np.frombuffer(body, dtype="<u4").reshape(-1, 2).astype(np.int64)
    if rec.shape[0] < 2:
        raise FileFormatError(p, "fewer than two records")
    if np.any(np.diff(rec[:, 0]) < 0) or np.any(np.diff(rec[:, 1]) < 0):
        i = int(np.flatnonzero((np.diff(rec[:, 0]) < 0) | (np.diff(rec[:, 1]) < 0))[0]) + 1
        raise FileFormatError(p, f"record {i}: tick or byte position decreases")
    start = _UNIX + dt.timedelta(seconds=seconds + fraction)
    week, tow = datetime_to_gps(start)
    return TimeTag(
        version=version,
        week=week,
        start_tow_s=tow,
        tick_start_ms=int(tick_start),
        ms=rec[:, 0],
        fpos=rec[:, 1],
        path=p,
    )


@dataclass(frozen=True)
class TickFit:
    """GPS time of a sensor tick: ``t = start + (c0 + c1 tick) / 1000``."""

    start_tow_s: float
    c0_ms: float
    c1: float
    #: RMS and max |residual| of the records about the line (ms): the logging jitter.
    rms_ms: float
    max_ms: float
    #: Whether the byte positions counted CRLF line ends.
    crlf: bool

    def __call__(self, tick_ms: np.ndarray) -> np.ndarray:
        return self.start_tow_s + (self.c0_ms + self.c1 * np.asarray(tick_ms, float)) / 1000.0


def fit_ticks(
    tag: TimeTag, data_path: str | os.PathLike[str], lines: np.ndarray, ticks_ms: np.ndarray
) -> TickFit:
    """Fits GPS time to the sensor ticks (module notes): ``ticks_ms[i]`` is the tick of the
    data row on line ``lines[i]`` (1-based) of ``data_path``."""
    p = Path(data_path)
    raw = p.read_bytes()
    lengths = np.array([len(x) for x in raw.split(b"\n")], dtype=np.int64)
    ended = raw.endswith(b"\n")
    if ended:
        lengths = lengths[:-1]
    # Byte offset after each line as the file is (the last line may lack its line end).
    native = np.cumsum(lengths + 1) - (0 if ended else 1)
    tick_of_line = np.full(lengths.size + 1, np.nan)
    tick_of_line[np.asarray(lines, dtype=np.int64)] = ticks_ms
    # A log converted from CRLF counted one more byte per line end when it was written;
    # the count that fits the ticks (the wrong one drifts by a byte a line) is the one.
    fits = [_fit_line(tag, native, tick_of_line, p, crlf=False)]
    if b"\r\n" not in raw:
        crlf_ends = native + np.minimum(np.arange(1, lengths.size + 1), lengths.size - (not ended))
        fits.append(_fit_line(tag, crlf_ends, tick_of_line, p, crlf=True))
    fits = [f for f in fits if f is not None]
    if not fits:
        raise FileFormatError(p, "its tag file has fewer than two records after a data line")
    best, ends = min(fits, key=lambda f: f[0].rms_ms)
    # The logger may have stopped mid-line, and that partial line have been cut off.
    if tag.fpos[-1] > ends[-1] + int(lengths.max()) + 2:
        raise FileFormatError(
            p, f"shorter ({ends[-1]} bytes) than its tag file says ({tag.fpos[-1]} bytes)"
        )
    rate = best.c1 - 1.0
    if not (abs(rate) <= MAX_CLOCK_RATE and best.rms_ms <= MAX_JITTER_MS):
        raise FileFormatError(
            tag.path or p,
            f"its records do not fit the ticks of {p.name}: clock rate {rate:+.2e} (at most "
            f"{MAX_CLOCK_RATE:g}), jitter {best.rms_ms:.4g} ms RMS (at most "
            f"{MAX_JITTER_MS:g}): not this log's tag file, or the tick column's unit "
            "([imu_text] time_scale_s) is wrong",
        )
    return best


def _fit_line(
    tag: TimeTag, ends: np.ndarray, tick_of_line: np.ndarray, p: Path, crlf: bool
) -> tuple[TickFit, np.ndarray] | None:
    """The straight-line fit with the line ``ends`` (byte offsets after each line as the
    logger counted them), or None with fewer than two usable records."""
    # The last line complete at each record (1-based line number; 0: none yet).
    last = np.searchsorted(ends, tag.fpos, side="right")
    tick = tick_of_line[last]
    ok = np.isfinite(tick) & (last > 0)
    if ok.sum() < 2:
        return None
    tick, ms = tick[ok], tag.ms[ok].astype(float)
    a = np.column_stack([np.ones_like(tick), tick - tick[0]])
    (c0, c1), *_ = np.linalg.lstsq(a, ms, rcond=None)
    resid = ms - a @ [c0, c1]
    fit = TickFit(
        start_tow_s=tag.start_tow_s,
        c0_ms=float(c0 - c1 * tick[0]),
        c1=float(c1),
        rms_ms=float(np.sqrt(np.mean(resid**2))),
        max_ms=float(np.max(np.abs(resid))),
        crlf=crlf,
    )
    return fit, ends


__all__ = ["TickFit", "TimeTag", "fit_ticks", "read_timetag"]
