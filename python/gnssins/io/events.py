"""Event files (camera exposures, scanner sync pulses): GPS times at which the sensor
products are wanted.

Detected by content:

* u-blox binary log (``.ubx``, UBX sync bytes ``B5 62``): the TIM-TM2 time marks read
  with pyubx2; every new rising edge with a valid GNSS time is one event, named
  ``<channel>-<count>`` (the receiver's own counter);
* RTKLIB event output (``*_events.pos`` of rnx2rtkp; ``%`` header lines): the solution
  lines' times (calendar GPST/UTC or week + seconds) through the RTKLIB reader;
* generic text: one event a line, whitespace- or comma-separated, ``#`` comments; the
  first column GPS seconds of week, an optional second column the event's name.

Times are seconds of the first event's GPS week (the week, when the file tells it, is
returned too). Events must be strictly increasing.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gnssins.errors import FileFormatError
from gnssins.io._util import check_increasing, read_lines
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


def read_events(path: str | os.PathLike[str]) -> Events:
    """Reads an event file of any supported kind (see the module)."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such file")
    with open(p, "rb") as f:
        head = f.read(4096)
    if not head.strip():
        raise FileFormatError(p, "empty event file")
    if head.startswith(_UBX_SYNC) or (_UBX_SYNC in head and b"\x00" in head):
        ev = _read_ubx(p)
    elif head.lstrip().startswith(b"%"):
        ev = _read_rtklib(p)
    else:
        ev = _read_text(p)
    if len(ev) == 0:
        raise FileFormatError(p, "no events")
    return ev


def _read_text(p: Path) -> Events:
    times: list[float] = []
    names: list[str] = []
    linenos: list[int] = []
    for i, line in enumerate(read_lines(p), start=1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        f = s.replace(",", " ").split()
        try:
            t = float(f[0])
        except ValueError:
            raise FileFormatError(p, f"not a GPS time: {f[0]!r}", i) from None
        if not np.isfinite(t) or not 0.0 <= t < 2 * WEEK_S:
            raise FileFormatError(p, f"GPS seconds of week out of range: {f[0]}", i)
        times.append(t)
        names.append(f[1] if len(f) > 1 else str(len(times)))
        linenos.append(i)
    t_arr = np.array(times)
    check_increasing(p, t_arr, np.array(linenos))
    return Events(time_s=t_arr, names=names, source="text")


def _read_rtklib(p: Path) -> Events:
    from gnssins.io.gnss import read_rtklib_pos

    g = read_rtklib_pos(p)
    return Events(
        time_s=np.asarray(g.time_s, dtype=float),
        names=[str(i + 1) for i in range(len(g))],
        source="rtklib",
        week=g.week,
    )


def _read_ubx(p: Path) -> Events:
    from pyubx2 import UBXReader
    from pyubx2.exceptions import UBXParseError, UBXStreamError

    times: list[float] = []
    names: list[str] = []
    week0: int | None = None
    with open(p, "rb") as stream:
        reader = UBXReader(stream, protfilter=2, quitonerror=0, msgmode=0)
        try:
            for _, msg in reader:
                if msg is None or msg.identity != "TIM-TM2":
                    continue
                # A new rising edge whose time is a valid GNSS time.
                if not (msg.newRisingEdge and msg.time):
                    continue
                if week0 is None:
                    week0 = int(msg.wnR)
                t = (int(msg.wnR) - week0) * WEEK_S + msg.towMsR * 1e-3 + msg.towSubMsR * 1e-9
                times.append(t)
                names.append(f"{msg.ch}-{msg.count}")
        except (UBXParseError, UBXStreamError) as e:
            raise FileFormatError(p, f"unreadable u-blox log ({e})") from None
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
