"""Event files (camera exposures, scanner sync pulses): GPS times at which the sensor
products are wanted.

Detected by content:

* u-blox binary log (``.ubx``, UBX sync bytes ``B5 62``): the TIM-TM2 time marks, each
  found by its header and checked (length, checksum, ranges); every new rising edge with
  a valid time is one event, named ``<channel>-<count>`` (the receiver's own counter);
  marks in UTC are carried to GPS time, marks in the receiver's own time refused;
* RTKLIB event output (``*_events.pos`` of rnx2rtkp; ``%`` header lines): the solution
  lines' times (calendar GPST/UTC or week + seconds) through the RTKLIB reader;
* generic text: one event a line, whitespace- or comma-separated, ``#`` comments; the
  first column GPS seconds of week, an optional second column the event's name.

Times are seconds of the first event's GPS week (the week, when the file tells it, is
returned too). Events must be strictly increasing.
"""

from __future__ import annotations

import datetime as dt
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gnssins.errors import FileFormatError
from gnssins.io._util import _is_float, check_increasing, read_text
from gnssins.units import WEEK_S

_UBX_SYNC = b"\xb5\x62"


@dataclass(frozen=True)
class Events:
    """Event times and names."""

    #: (m,) GPS seconds (of ``week`` when known).
    time_s: np.ndarray
    #: One name per event: its name column, the receiver's counter, or its number.
    names: list[str]
    #: Where they came from: "text", "rtklib" or "ubx".
    source: str
    week: int | None = None

    def __len__(self) -> int:
        return int(self.time_s.size)


def read_events(path: str | os.PathLike[str], notes: list[str] | None = None) -> Events:
    """Reads an event file of any supported kind (see the module); what was left out (a
    partial last line, damaged u-blox messages) is told in ``notes``."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such file")
    with open(p, "rb") as f:
        head = f.read(4096)
    if not head.strip():
        raise FileFormatError(p, "empty event file")
    told = notes if notes is not None else []
    if head.startswith(_UBX_SYNC) or (_UBX_SYNC in head and b"\x00" in head):
        ev = _read_ubx(p, told)
    elif head.lstrip().startswith(b"%"):
        ev = _read_rtklib(p)
    else:
        ev = _read_text(p, told)
    if len(ev) == 0:
        raise FileFormatError(p, "no events")
    return ev


def _read_text(p: Path, notes: list[str]) -> Events:
    """One event a line: GPS seconds of week, then an optional name; nothing else."""
    # Commas separate as whitespace does.
    text = read_text(p).replace(",", " ")
    # A logger stopped mid-line: what follows the last line end is a partial record.
    cut = max(text.rfind("\n"), text.rfind("\r")) + 1
    if text[cut:].split("#", 1)[0].strip():
        text = text[:cut]
        n = len(text.splitlines()) + 1
        notes.append(f"{p.name}, line {n}: partial last line (no line end), left out")
    tokens, count = _line_fields(text)
    wide = np.flatnonzero(count > 2)
    if wide.size:
        i = int(wide[0])
        raise FileFormatError(
            p, f"{count[i]} fields: an event line holds a GPS time and an optional name", i + 1
        )
    used = np.flatnonzero(count > 0)
    linenos = (used + 1).tolist()
    named = count[used] == 2
    if named.all():  # every event named: time, name, time, name, ...
        times, names = tokens[0::2], tokens[1::2]
    elif not named.any():  # none named: by their number
        times, names = tokens, [str(k + 1) for k in range(len(tokens))]
    else:
        first = (np.cumsum(count) - count)[used].tolist()
        times = [tokens[k] for k in first]
        names = [
            tokens[k + 1] if n else str(j + 1)
            for j, (k, n) in enumerate(zip(first, named.tolist(), strict=True))
        ]
    try:
        t_arr = np.array(times, dtype=float)
    except ValueError:
        k = next(k for k, x in enumerate(times) if not _is_float(x))
        raise FileFormatError(p, f"not a GPS time: {times[k]!r}", linenos[k]) from None
    bad = np.flatnonzero(~(np.isfinite(t_arr) & (t_arr >= 0.0) & (t_arr < 2 * WEEK_S)))
    if bad.size:
        k = int(bad[0])
        raise FileFormatError(p, f"GPS seconds of week out of range: {times[k]}", linenos[k])
    lineno = np.array(linenos)
    check_increasing(p, t_arr, lineno)
    if len(set(names)) < len(names):
        seen: dict[str, int] = {}
        for k, n in enumerate(names):
            if n in seen:
                raise FileFormatError(
                    p, f"event name {n!r} also on line {linenos[seen[n]]}", linenos[k]
                )
            seen[n] = k
    return Events(time_s=t_arr, names=names, source="text")


def _line_fields(text: str) -> tuple[list[str], np.ndarray]:
    """All whitespace-separated fields of ``text`` in order, and how many each line of
    ``text.splitlines()`` holds (``#`` comments left out). Plain ASCII files (lines ended
    by \\n or \\r\\n) are counted on their bytes at once: 1e6 events in well under a
    second; anything else line by line."""
    plain = (
        text.isascii()
        and "#" not in text
        and not any(c in text for c in "\v\f\x1c\x1d\x1e\x1f")
        and text.count("\r") == text.count("\r\n")
    )
    if plain:
        b = np.frombuffer(text.encode("ascii"), dtype=np.uint8)
        newline = b == 10
        filled = ~(newline | (b == 9) | (b == 13) | (b == 32))
        starts = np.flatnonzero(filled & ~np.concatenate([[False], filled[:-1]]))
        ends = np.flatnonzero(newline)
        n_lines = ends.size + (0 if text.endswith("\n") or not text else 1)
        # A field's line: the line ends before it.
        count = np.bincount(np.searchsorted(ends, starts), minlength=n_lines)[:n_lines]
        tokens = text.split()
        if len(tokens) == count.sum():
            return tokens, count
    fields = [line.split("#", 1)[0].split() for line in text.splitlines()]
    count = np.fromiter(map(len, fields), dtype=np.int64, count=len(fields))
    return [x for f in fields for x in f], count


def _read_rtklib(p: Path) -> Events:
    from gnssins.io.gnss import read_rtklib_pos

    g = read_rtklib_pos(p)
    return Events(
        time_s=np.asarray(g.time_s, dtype=float),
        names=[str(i + 1) for i in range(len(g))],
        source="rtklib",
        week=g.week,
    )


#: A TIM-TM2 message: sync, class 0x0D, id 0x03, and its fixed payload length.
_TM2_HEADER = _UBX_SYNC + b"\x0d\x03"
_TM2_LENGTH = 28


def _read_ubx(p: Path, notes: list[str]) -> Events:
    """The TIM-TM2 time marks of a u-blox log, found by their header and decoded one by
    one by pyubx2 (which checks the checksum), then their length and sub-millisecond
    range checked: nothing else of the log is parsed, so other protocols and damage
    between messages do not matter (pyubx2's stream reader stopped at a ``$G`` followed
    by a byte that is not UTF-8); damaged marks are counted in a note. Marks in UTC are
    carried to GPS time by the leap seconds; marks in the receiver's own time base are
    refused (they are no GNSS time)."""
    from pyubx2 import VALCKSUM, UBXReader
    from pyubx2.exceptions import UBXMessageError, UBXParseError, UBXTypeError

    from gnssins.io.gnss import GPS_EPOCH, gps_minus_utc

    data = p.read_bytes()
    times: list[float] = []
    names: list[str] = []
    week0: int | None = None
    damaged = beyond = utc = 0
    k = data.find(_TM2_HEADER)
    while k >= 0:
        frame = data[k : k + 8 + _TM2_LENGTH]
        length = int.from_bytes(data[k + 4 : k + 6], "little")
        try:
            if length != _TM2_LENGTH or len(frame) < 8 + _TM2_LENGTH:
                raise UBXParseError("length")
            # pyubx2 decodes the message (and checks its checksum).
            msg = UBXReader.parse(frame, validate=VALCKSUM)
        except (UBXParseError, UBXMessageError, UBXTypeError):
            damaged += 1
            k = data.find(_TM2_HEADER, k + 1)
            continue
        k = data.find(_TM2_HEADER, k + len(frame))
        if not (msg.newRisingEdge and msg.time):
            continue
        ch, count, wn = int(msg.ch), int(msg.count), int(msg.wnR)
        tow_ms, sub_ns = int(msg.towMsR), int(msg.towSubMsR)
        if sub_ns > 999_999 or tow_ms >= WEEK_S * 1000:
            beyond += 1
            continue
        base = int(msg.timeBase)
        if base not in (1, 2):
            kind = "the receiver's local time" if base == 0 else "a reserved time base"
            raise FileFormatError(
                p,
                f"TIM-TM2 mark {ch}-{count} is in {kind}, not GNSS time or UTC: set the "
                "receiver's time grid to GPS or UTC (CFG-TP5)",
            )
        t_week = tow_ms * 1e-3 + sub_ns * 1e-9
        if base == 2:
            utc += 1
            moment = GPS_EPOCH + dt.timedelta(weeks=wn, seconds=t_week)
            t_week += gps_minus_utc(moment)
        if week0 is None:
            week0 = wn
        times.append((wn - week0) * WEEK_S + t_week)
        names.append(f"{ch}-{count}")
    if damaged or beyond:
        notes.append(
            f"{p.name}: {damaged} damaged TIM-TM2 messages (length, checksum, or cut off) "
            f"and {beyond} with a time beyond its range left out"
        )
    if utc:
        notes.append(f"{p.name}: {utc} time marks in UTC, carried to GPS time")
    if not times:
        raise FileFormatError(p, "no TIM-TM2 time marks with a rising edge in the u-blox log")
    t_arr = np.array(times)
    check_increasing(p, t_arr)
    return Events(time_s=t_arr, names=names, source="ubx", week=week0)


def write_events(path: str | os.PathLike[str], time_s: np.ndarray, names: list[str]) -> None:
    """Writes the generic event text file (GPS seconds of week, name)."""
    from gnssins.io._util import atomic_file

    lines = ["# time_s name (GPS seconds of week)"]
    lines += [f"{t:.6f} {n}" for t, n in zip(time_s, names, strict=True)]
    with atomic_file(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
