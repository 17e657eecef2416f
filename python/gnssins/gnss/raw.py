"""GNSS from raw observations: rover (and base) logs through RTKLIB, the well-kept open GNSS
engine (Debian's ``rtklib`` package: ``rnx2rtkp``, ``convbin``), to the ``.pos`` that
``process`` reads.

* Inputs: RINEX 2/3 observation files (recognised by their header), a VectorNav
  raw-measurement CSV (:mod:`gnssins.gnss.vectornav`, by its header), or a receiver log
  that ``convbin`` turns into RINEX (u-blox ``.ubx`` first; ``convbin`` knows the format
  by the file's extension). Navigation files: ``--nav`` (RINEX nav, any number), else the
  ones convbin wrote, else a RINEX nav beside the rover with the same name (``.05n``,
  ``.nav``, ``.rnx`` ...).
* Options (docs/algorithms.md, "Raw GNSS through RTKLIB"): kinematic, combined forward +
  backward, fix-and-hold, L1+L2, velocities in the output (estimated with RTKLIB's
  dynamics model when the rover logs at 1 Hz or faster), the elevation mask and
  systems given, the base position from the base's RINEX header or given; any other
  RTKLIB option passes through (``options``).
* Checked before RTKLIB runs: the tools on PATH, every file there, rover and base with
  common epochs, a base position in the header when "rinex" is asked. After: RTKLIB's
  version (2.4.2 or newer) and at least one solution epoch.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import hashlib
import itertools
import json
import math
import re
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from gnssins.config import GnssRawSection, ProcessConfig, per_axis
from gnssins.errors import FileFormatError, InputError
from gnssins.gnss import vectornav
from gnssins.io.gnss import Q_NAMES, gps_to_datetime, read_rtklib_pos

#: The Debian package that has rnx2rtkp and convbin.
DEBIAN_PACKAGE = "rtklib"
#: Oldest RTKLIB whose options gnssins writes.
MIN_VERSION = (2, 4, 2)
#: RTKLIB's navigation-system bits (pos1-navsys) per system letter.
SYSTEM_BITS = {"G": 1, "S": 2, "R": 4, "E": 8, "J": 16, "C": 32, "I": 64}
#: The longest RTKLIB run allowed (s).
TIMEOUT_S = 3600.0
#: A gap: an interval between solutions longer than this many median intervals.
GAP_FACTOR = 1.5
#: Rover observation interval (s) up to which the velocities are estimated (dynamics).
DYNAMICS_MAX_INTERVAL_S = 1.0

Mode = Literal["kinematic", "static", "single"]
Solution = Literal["combined", "forward", "backward"]


@dataclass(frozen=True)
class RawGnss:
    """What to give RTKLIB (the ``[gnss_raw]`` table and ``gnssins gnss``)."""

    rover: Path
    base: Path | None = None
    nav: tuple[Path, ...] = ()
    #: "rinex" (the base's APPROX POSITION XYZ) or "LAT,LON,H" (deg, deg, m ellipsoidal).
    base_position: str = "rinex"
    mode: Mode = "kinematic"
    solution: Solution = "combined"
    elevation_mask_deg: float = 15.0
    systems: str = "GREC"
    #: Any other RTKLIB option, e.g. {"pos1-frequency": "l1"} (they win over gnssins').
    options: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class RinexHeader:
    """What gnssins reads of a RINEX observation file."""

    path: Path
    version: float
    #: APPROX POSITION XYZ (m), None when missing or zero.
    approx_xyz: tuple[float, float, float] | None
    #: First and last epoch, and the median interval between the first epochs (s).
    first: dt.datetime
    last: dt.datetime
    interval_s: float


@dataclass
class GnssSummary:
    """What RTKLIB made of the data."""

    pos: Path
    version: str
    mode: str
    epochs: int
    #: Share of epochs per quality ("fix", "float", "single", ...).
    shares: dict[str, float]
    #: Ratio of the fixed epochs: min, 5 %, median.
    ratio: dict[str, float]
    satellites: dict[str, float]
    #: Gaps between solutions (start, end GPST as text, seconds).
    gaps: list[tuple[str, str, float]]
    base_position: str
    first: str
    last: str
    options: dict[str, str]
    #: What convbin's conversions of receiver logs left out (:func:`convbin_losses`).
    notes: list[str] = dataclasses.field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """A JSON-friendly mapping."""
        d = dataclasses.asdict(self)
        d["pos"] = str(self.pos)
        return d

    def lines(self) -> list[str]:
        """The summary for the console, a line each."""
        share = ", ".join(f"{k} {100 * v:.1f} %" for k, v in self.shares.items() if v > 0)
        out = [
            f"{self.pos}: {self.epochs} epochs {self.first} - {self.last} GPST ({self.mode}); "
            f"{share}",
            f"satellites min {self.satellites['min']:.0f}, median {self.satellites['median']:.0f}",
        ]
        if self.ratio:
            out.append(
                f"ratio of fixed epochs: min {self.ratio['min']:.1f}, 5 % "
                f"{self.ratio['p5']:.1f}, median {self.ratio['median']:.1f}"
            )
        gaps = (
            f"{len(self.gaps)} gaps, longest {max(g[2] for g in self.gaps):.0f} s"
            if self.gaps
            else "no gaps"
        )
        out.append(f"{gaps}; base position {self.base_position}; RTKLIB {self.version}")
        return out + self.notes


def tool(name: str) -> str:
    """The path of an RTKLIB program on PATH, or a one-line error naming the package."""
    p = shutil.which(name)
    if p is None:
        raise InputError(
            f"RTKLIB's {name} is not on PATH: install Debian's {DEBIAN_PACKAGE} package "
            f"(apt-get install {DEBIAN_PACKAGE})"
        )
    return p


_EPOCH2 = re.compile(r"^ (\d\d) ([ \d]\d) ([ \d]\d) ([ \d]\d) ([ \d]\d) ([ \d]\d\.\d+)\s+[0-6]")
# RINEX 3 asks for I2.2 (zero-padded) fields; Emlid's convbin writes "2023  6 29".
_EPOCH3 = re.compile(r"^> (\d{4}) ([ \d]\d) ([ \d]\d) ([ \d]\d) ([ \d]\d) ([ \d]\d\.\d+)\s+[0-6]")


def is_rinex_obs(path: Path) -> bool:
    """Whether a file is a RINEX observation file (by its first header line)."""
    with open(path, "rb") as f:
        first = f.readline(200).decode("ascii", errors="replace")
    return "RINEX VERSION / TYPE" in first and first[20:21] in ("O", "o")


def _stamp(m: re.Match[str], path: Path, line: int) -> dt.datetime:
    """The epoch time of a RINEX epoch line; a date or time that does not exist (month
    13, minute 61, seconds of 61 or more) refused naming the line."""
    y = int(m.group(1))
    if y < 100:
        y += 2000 if y < 80 else 1900
    month, day, hour, minute = (int(m.group(k)) for k in (2, 3, 4, 5))
    sec = float(m.group(6))
    try:
        if not 0.0 <= sec < 61.0:
            raise ValueError(f"second {sec:g}")
        return dt.datetime(y, month, day, hour, minute) + dt.timedelta(seconds=sec)
    except (ValueError, OverflowError) as e:
        stamp = m.group(0).strip()
        raise FileFormatError(path, f"epoch {stamp!r}: no such time ({e})", line) from None


def read_rinex_header(path: Path) -> RinexHeader:
    """The header facts and the epoch range of a RINEX 2/3 observation file."""
    version = 0.0
    xyz = None
    epochs: list[dt.datetime] = []
    last = None
    i = 0
    with open(path, encoding="ascii", errors="replace") as f:
        for i, line in enumerate(f, start=1):
            label = line[60:].strip()
            if i == 1:
                try:
                    version = float(line[:9])
                except ValueError:
                    raise FileFormatError(path, "bad RINEX version", 1) from None
            if label == "APPROX POSITION XYZ":
                try:
                    v = tuple(float(line[k : k + 14]) for k in (0, 14, 28))
                except ValueError:
                    raise FileFormatError(path, "bad APPROX POSITION XYZ", i) from None
                xyz = v if any(abs(x) > 1.0 for x in v) else None
            if label == "END OF HEADER":
                break
        pattern = _EPOCH3 if version >= 3 else _EPOCH2
        for k, line in enumerate(f, start=i + 1):
            m = pattern.match(line)
            if m:
                last = _stamp(m, path, k)
                if len(epochs) < 20:
                    epochs.append(last)
    if not epochs or last is None:
        raise FileFormatError(path, "no observation epochs")
    steps = [d for a, b in itertools.pairwise(epochs) if (d := (b - a).total_seconds()) > 0]
    interval = float(np.median(steps)) if steps else 0.0
    return RinexHeader(
        path=path,
        version=version,
        approx_xyz=xyz,  # type: ignore[arg-type]
        first=epochs[0],
        last=last,
        interval_s=interval,
    )


def _to_rinex(path: Path, work: Path, name: str) -> tuple[Path, list[Path]]:
    """A RINEX observation file for ``path`` (itself, or convbin's conversion in
    ``work``) and the navigation files convbin wrote."""
    if not path.is_file():
        raise FileFormatError(path, "no such file")
    if is_rinex_obs(path):
        return path, []
    if vectornav.is_rawmeas_csv(path):
        return vectornav.write_rinex(path, work / f"{name}.obs"), []
    convbin = tool("convbin")
    obs, nav = work / f"{name}.obs", work / f"{name}.nav"
    r = subprocess.run(
        [convbin, "-o", str(obs), "-n", str(nav), "-od", "-os", str(path)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    if r.returncode != 0 or not obs.is_file() or obs.stat().st_size == 0:
        why = (r.stderr.strip().splitlines() or ["no observations"])[-1][-120:]
        raise FileFormatError(
            path, f"not RINEX, and convbin could not convert it (by its extension: .ubx ...): {why}"
        )
    return obs, [nav] if nav.is_file() and nav.stat().st_size > 0 else []


def _rinex2_to_3(path: Path, out: Path) -> Path:
    """convbin's RINEX 3.04 of the RINEX 2 observations ``path``, written to ``out``."""
    r = subprocess.run(
        [tool("convbin"), "-r", "rinex", "-v", "3.04", "-od", "-os", "-o", str(out), str(path)],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    if r.returncode != 0 or not out.is_file() or out.stat().st_size == 0:
        why = (r.stderr.strip().splitlines() or ["no observations"])[-1][-120:]
        raise FileFormatError(path, f"RINEX 2, and convbin could not turn it into RINEX 3: {why}")
    return out


#: UBX-RXM-RAWX (class 0x02, id 0x15) and the older RXM-RAW (0x02 0x10, GPS L1 only).
_RAWX = b"\xb5\x62\x02\x15"
_RAW = b"\xb5\x62\x02\x10"
#: A RAWX measurement's system (gnssId) as its RINEX letter and its signal (sigId) as
#: RINEX's band digit and name (u-blox's interface description, RXM-RAWX, and RINEX
#: 3.04's observation codes).
_UBX_SIGNALS: dict[int, tuple[str, dict[int, tuple[str, str]]]] = {
    0: (
        "G",
        {0: ("1", "L1 C/A"), 3: ("2", "L2C"), 4: ("2", "L2C"), 6: ("5", "L5"), 7: ("5", "L5")},
    ),
    1: ("S", {0: ("1", "L1")}),
    2: (
        "E",
        {
            0: ("1", "E1"),
            1: ("1", "E1"),
            3: ("5", "E5a"),
            4: ("5", "E5a"),
            5: ("7", "E5b"),
            6: ("7", "E5b"),
        },
    ),
    3: (
        "C",
        {
            0: ("2", "B1I"),
            1: ("2", "B1I"),
            2: ("7", "B2I"),
            3: ("7", "B2I"),
            5: ("1", "B1C"),
            6: ("1", "B1C"),
            7: ("5", "B2a"),
        },
    ),
    5: (
        "J",
        {0: ("1", "L1 C/A"), 1: ("1", "L1S"), 4: ("2", "L2C"), 5: ("2", "L2C"), 8: ("5", "L5")},
    ),
    6: ("R", {0: ("1", "G1"), 2: ("2", "G2")}),
}


def ubx_signals(log: Path, limit: int = 200) -> set[tuple[str, str, str]]:
    """The signals of a u-blox log's raw measurements, as (RINEX letter, band digit,
    name): from its first ``limit`` RXM-RAWX messages (found by their header, decoded by
    pyubx2, damaged ones skipped), or GPS L1 for the older RXM-RAW; empty for none."""
    from pyubx2 import VALCKSUM, UBXReader
    from pyubx2.exceptions import UBXMessageError, UBXParseError, UBXTypeError

    data = log.read_bytes()
    out: set[tuple[str, str, str]] = set()
    if data.find(_RAW) >= 0:
        out.add(("G", "1", "L1 C/A"))
    k, seen = data.find(_RAWX), 0
    while k >= 0 and seen < limit:
        length = int.from_bytes(data[k + 4 : k + 6], "little")
        frame = data[k : k + 8 + length]
        try:
            msg = UBXReader.parse(frame, validate=VALCKSUM)
            for i in range(1, int(msg.numMeas) + 1):
                sys, signals = _UBX_SIGNALS.get(int(getattr(msg, f"gnssId_{i:02d}")), ("", {}))
                band = signals.get(int(getattr(msg, f"sigId_{i:02d}")))
                if sys and band:
                    out.add((sys, *band))
            seen += 1
        except (UBXParseError, UBXMessageError, UBXTypeError, AttributeError):
            pass
        k = data.find(_RAWX, k + 1)
    return out


def rinex_bands(path: Path) -> set[tuple[str, str]]:
    """The (RINEX letter, band digit) of a RINEX 3 observation file's header types."""
    out: set[tuple[str, str]] = set()
    sys = ""
    with open(path, encoding="ascii", errors="replace") as f:
        for line in f:
            label = line[60:].strip()
            if label == "END OF HEADER":
                break
            if label == "SYS / # / OBS TYPES":
                sys = line[0] if line[0] != " " else sys
                out |= {(sys, code[1]) for code in line[7:60].split() if len(code) == 3}
    return out


def convbin_losses(log: Path, rinex: Path) -> str | None:
    """One note naming the signals of the u-blox log ``log`` that convbin's RINEX
    ``rinex`` does not have (Debian's convbin kept only GPS L1/L2 and Galileo E1 of a
    recent dual-frequency log); None when it has them all, or for another log format."""
    if log.suffix.lower() != ".ubx":
        return None
    kept = rinex_bands(rinex)
    lost = sorted(
        {f"{sys} {name}" for sys, band, name in ubx_signals(log) if (sys, band) not in kept}
    )
    if not lost:
        return None
    return (
        f"{log.name}: convbin's RINEX lacks signals the log has ({', '.join(lost)}): "
        "not used; a newer convbin (RTKLIB demo5) converts them"
    )


#: The first line of a GPS, Galileo or BeiDou record of a RINEX 3 navigation file, and
#: of a RINEX 2 GPS one.
_NAV3 = re.compile(r"^([GEC])\d\d (\d{4}) (\d\d) (\d\d) (\d\d) (\d\d) (\d\d)")
_NAV2 = re.compile(r"^[ \d]\d ([ \d]\d) ([ \d]\d) ([ \d]\d) ([ \d]\d) ([ \d]\d) ([ \d]\d\.\d)")


def nav_first_epoch(path: Path) -> dt.datetime:
    """The earliest clock epoch of a navigation file's GPS, Galileo or BeiDou records
    (RINEX 3, or RINEX 2 GPS), in its system's calendar time; refused naming the file
    when it has none."""
    first: dt.datetime | None = None
    body = False
    with open(path, encoding="ascii", errors="replace") as f:
        for line in f:
            if not body:
                body = line[60:].strip() == "END OF HEADER"
                continue
            m = _NAV3.match(line)
            if m:
                y, mo, d, h, mi, sec = (int(g) for g in m.groups()[1:])
            else:
                m2 = _NAV2.match(line)
                if not m2:
                    continue
                y2, mo, d, h, mi = (int(g) for g in m2.groups()[:5])
                y, sec = y2 + (2000 if y2 < 80 else 1900), int(float(m2.group(6)))
            try:
                t = dt.datetime(y, mo, d, h, mi, sec)
            except ValueError:
                continue
            first = t if first is None or t < first else first
    if first is None:
        raise FileFormatError(path, "no GPS, Galileo or BeiDou record: not a navigation file")
    return first


def _nav_beside(rover: Path) -> list[Path]:
    # 07590920.05o -> 07590920.05n / .05N / .05g; x.obs -> x.nav; RINEX 3 *_MO.rnx -> *_MN.rnx
    s = rover.name
    cands = []
    if len(s) > 1 and s[-1] in "oO":
        cands += [s[:-1] + c for c in "nNgGpP"]
    cands += [rover.stem + ext for ext in (".nav", ".NAV", ".rnx")]
    cands += [s.replace("_MO.", "_MN.")]
    found = []
    for c in cands:
        p = rover.with_name(c)
        if p != rover and p.is_file() and p not in found:
            found.append(p)
    return found


def _llh_of(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, h = (float(x) for x in text.split(","))
    except ValueError:
        raise InputError(
            f"base position {text!r}: 'rinex' or LAT,LON,H (deg, deg, m ellipsoidal)"
        ) from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 360 and math.isfinite(h)):
        raise InputError(f"base position {text!r}: latitude or longitude out of range")
    return lat, lon, h


def options_text(s: RawGnss, rover: RinexHeader) -> dict[str, str]:
    """The RTKLIB options gnssins writes for ``s`` (then ``s.options`` on top)."""
    bits = 0
    for c in s.systems.upper():
        if c not in SYSTEM_BITS:
            raise InputError(f"systems {s.systems!r}: letters of {''.join(SYSTEM_BITS)}")
        bits |= SYSTEM_BITS[c]
    if not 0 <= s.elevation_mask_deg < 90:
        raise InputError(f"elevation mask {s.elevation_mask_deg}: must lie in [0, 90) deg")
    o = {
        "pos1-posmode": s.mode,
        "pos1-soltype": s.solution,
        # RTKLIB 2.4.3's spelling (l1+l2 is refused and L1 alone used).
        "pos1-frequency": "l1+2",
        # Broadcast (Klobuchar) ionosphere and Saastamoinen troposphere: RTKLIB's defaults
        # are none (a single-point solution metres off); in relative modes they model
        # what the baseline does not cancel.
        "pos1-ionoopt": "brdc",
        "pos1-tropopt": "saas",
        "pos1-elmask": f"{s.elevation_mask_deg:g}",
        "pos1-navsys": str(bits),
        "pos2-armode": "fix-and-hold" if s.mode != "single" else "off",
        "out-solformat": "llh",
        "out-outhead": "on",
        "out-timesys": "gpst",
        "out-outvel": "on",
    }
    if s.mode == "kinematic":
        fast = 0 < rover.interval_s <= DYNAMICS_MAX_INTERVAL_S
        o["pos1-dynamics"] = "on" if fast else "off"
    if s.mode != "single":
        if s.base_position == "rinex":
            o["ant2-postype"] = "rinexhead"
        else:
            lat, lon, h = _llh_of(s.base_position)
            o.update(
                {
                    "ant2-postype": "llh",
                    "ant2-pos1": f"{lat:.9f}",
                    "ant2-pos2": f"{lon:.9f}",
                    "ant2-pos3": f"{h:.4f}",
                }
            )
    o.update({str(k): str(v) for k, v in s.options.items()})
    return o


def _check_overlap(rover: RinexHeader, base: RinexHeader) -> None:
    if rover.last < base.first or base.last < rover.first:
        f = "%Y-%m-%d %H:%M:%S"
        raise InputError(
            f"rover {rover.path.name} and base {base.path.name} have no common epochs (rover "
            f"{rover.first:{f}} - {rover.last:{f}}, base {base.first:{f}} - {base.last:{f}})"
        )


def _version(pos: Path) -> str:
    with open(pos, encoding="ascii", errors="replace") as f:
        for line in f:
            if not line.startswith("%"):
                break
            m = re.search(r"RTKLIB ver\.(\d+)\.(\d+)\.(\d+)(\S*)", line)
            if m:
                v = tuple(int(m.group(k)) for k in (1, 2, 3))
                if v < MIN_VERSION:
                    raise InputError(
                        f"RTKLIB {'.'.join(map(str, v))} is older than "
                        f"{'.'.join(map(str, MIN_VERSION))}: update Debian's {DEBIAN_PACKAGE}"
                    )
                return ".".join(m.group(k) for k in (1, 2, 3)) + m.group(4)
    return "unknown"


def content_hash(s: RawGnss) -> str:
    """A hash of the inputs' bytes and the options: a cached .pos is reused while equal."""
    h = hashlib.blake2b(digest_size=16)
    for p in [s.rover, *([s.base] if s.base else []), *s.nav]:
        h.update(str(p.name).encode())
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
    fields = dataclasses.asdict(s)
    for k in ("rover", "base", "nav"):
        fields.pop(k)
    h.update(json.dumps(fields, sort_keys=True).encode())
    return h.hexdigest()


def run_rtklib(s: RawGnss, out: str | Path) -> GnssSummary:
    """Runs convbin (when needed) and rnx2rtkp; writes ``out`` (.pos) only when RTKLIB
    produced a solution."""
    out = Path(out)
    rnx2rtkp = tool("rnx2rtkp")
    for p in s.nav:
        if not p.is_file():
            raise FileFormatError(p, "no such navigation file")
    if s.mode != "single" and s.base is None:
        raise InputError(f"{s.mode} processing needs a base (--base), or use --mode single")
    with tempfile.TemporaryDirectory(prefix="gnssins-rtklib-") as tmp:
        work = Path(tmp)
        rover, navs = _to_rinex(s.rover, work, "rover")
        rover_h = read_rinex_header(rover)
        notes = [n for n in [convbin_losses(s.rover, rover)] if n]
        files = [rover]
        base_h = None
        if s.mode != "single":
            assert s.base is not None
            base, base_navs = _to_rinex(s.base, work, "base")
            base_h = read_rinex_header(base)
            notes += [n for n in [convbin_losses(s.base, base)] if n]
            _check_overlap(rover_h, base_h)
            if s.base_position == "rinex" and base_h.approx_xyz is None:
                raise FileFormatError(
                    s.base,
                    "base position: no APPROX POSITION XYZ in the RINEX header: give "
                    "--base-position LAT,LON,H",
                )
            files.append(base)
            navs += base_navs
        nav = list(s.nav) or navs or _nav_beside(s.rover)
        if not nav:
            raise InputError(f"{s.rover}: no navigation file: name one with --nav")
        opts = options_text(s, rover_h)
        conf = work / "gnssins.conf"
        conf.write_text("".join(f"{k:<18} ={v}\n" for k, v in opts.items()), encoding="ascii")
        pos = work / "out.pos"
        cmd = [rnx2rtkp, "-k", str(conf), "-o", str(pos), *map(str, files), *map(str, nav)]
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise InputError(f"rnx2rtkp did not finish within {TIMEOUT_S:.0f} s") from None
        said = rtklib_messages(r.stderr)
        refused = [m for m in said if m.startswith("invalid option")]
        if refused:
            # RTKLIB goes on with its default for an option it does not take: refused here.
            raise InputError(
                f"rnx2rtkp {'; '.join(refused)}: not an option value this RTKLIB takes "
                "([gnss_raw] options, or gnssins' own)"
            )
        if r.returncode != 0 or not pos.is_file():
            why = (said[-1] if said else "no output")[-160:]
            raise InputError(f"rnx2rtkp failed on {s.rover.name}: {why}")
        version = _version(pos)
        summary = summarize(pos, opts, version, s.mode)
        summary.notes = notes
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(pos), str(out))
    summary.pos = out
    return summary


def rtklib_messages(stderr: str) -> list[str]:
    """What an RTKLIB tool said, one message a line: its progress lines (``processing
    ...``, overwritten in place by ``\\r``) left out, the temporary option file's name
    dropped from ``invalid option value X (file:line)``."""
    out = []
    for m in re.split(r"[\r\n]+", stderr):
        m = m.strip()
        if m and not m.startswith("processing"):
            out.append(re.sub(r"\s*\([^()]*:\d+\)$", "", m))
    return out


def _stamp_text(week: int | None, t: float) -> str:
    """GPST calendar time of a .pos epoch, to the millisecond."""
    return gps_to_datetime(week or 0, t).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]


def summarize(pos: Path, options: dict[str, str], version: str, mode: str) -> GnssSummary:
    """The summary of an RTKLIB .pos file (read by the reader ``process`` uses)."""
    with open(pos, encoding="ascii", errors="replace") as f:
        if not any(line.strip() and not line.startswith("%") for line in f):
            raise InputError(
                f"RTKLIB produced no solution for {pos.name} (no common satellites, no usable "
                "navigation data, or an elevation mask too high)"
            )
    g = read_rtklib_pos(pos)
    n = len(g)
    q = g.quality if g.quality is not None else np.zeros(n, dtype=int)
    shares = {name: float(np.mean(q == k)) for k, name in Q_NAMES.items()}
    ratio_all = g.ratio if g.ratio is not None else np.full(n, np.nan)
    fixed = ratio_all[(q == 1) & np.isfinite(ratio_all)]
    ratio = (
        {
            "min": float(fixed.min()),
            "p5": float(np.percentile(fixed, 5)),
            "median": float(np.median(fixed)),
        }
        if fixed.size
        else {}
    )
    t = g.time_s
    gaps: list[tuple[str, str, float]] = []
    if n > 2:
        dts = np.diff(t)
        med = float(np.median(dts))
        for i in np.flatnonzero(dts > GAP_FACTOR * med):
            gaps.append((_stamp_text(g.week, t[i]), _stamp_text(g.week, t[i + 1]), float(dts[i])))
    ref = "none (single point)"
    with open(pos, encoding="ascii", errors="replace") as f:
        for line in f:
            if line.startswith("% ref pos"):
                ref = line.split(":", 1)[1].strip()
                break
            if not line.startswith("%"):
                break
    ns = g.satellites if g.satellites is not None else np.array([])
    return GnssSummary(
        pos=pos,
        version=version,
        mode=mode,
        epochs=int(n),
        shares=shares,
        ratio=ratio,
        satellites={"min": float(ns.min()), "median": float(np.median(ns))} if ns.size else {},
        gaps=gaps,
        base_position=ref,
        first=_stamp_text(g.week, t[0]),
        last=_stamp_text(g.week, t[-1]),
        options=options,
    )


def tight_ranges(section: GnssRawSection, base: Path, work: Path) -> dict[str, Any]:
    """The rover's observations for tight coupling (``[gnss_raw] coupling = "tight"``):
    the core's ``run_filter`` ``ranges`` mapping (:func:`tight_settings` of
    :func:`tight_files`)."""
    return tight_settings(section, *tight_files(section, base, work))


def tight_files(section: GnssRawSection, base: Path, work: Path) -> tuple[Path, list[Path]]:
    """The rover as RINEX 3 (convbin's conversion in ``work`` when it is a receiver log or
    RINEX 2, gnssins' own of a VectorNav CSV: the core reads RINEX 3 observations) and
    the navigation files (RINEX 2 or 3) as for RTKLIB."""
    s = from_section(section, base)
    rover, navs = _to_rinex(s.rover, work, "tight-rover")
    if read_rinex_header(rover).version < 3.0:
        rover = _rinex2_to_3(rover, work / "tight-rover.obs")
    for p in s.nav:
        if not p.is_file():
            raise FileFormatError(p, "no such navigation file")
    nav = list(s.nav) or navs or _nav_beside(s.rover)
    if not nav:
        raise InputError(f"{s.rover}: no navigation file: name one in [gnss_raw] nav")
    return rover, nav


def tight_settings(section: GnssRawSection, obs: Path, nav: Sequence[Path]) -> dict[str, Any]:
    """The core's ``ranges`` mapping of the RINEX 3 observations ``obs`` and the
    navigation files ``nav`` with the settings of ``section`` (what ``tune`` varies)."""
    range_error = per_axis(section.range_error_sd_m)
    return {
        "obs": str(obs),
        "nav": [str(p) for p in nav],
        "systems": section.systems,
        "elevation_mask_rad": math.radians(section.elevation_mask_deg),
        "pseudorange_sd_m": section.pseudorange_sd_m,
        "range_rate_sd_mps": section.range_rate_sd_mps,
        "carrier_sd_m": section.carrier_sd_m if "carrier_tdcp" in section.observables else None,
        "doppler": "doppler" in section.observables,
        "clock": section.clock,
        "range_error_sd_m": list(range_error) if any(range_error) else None,
        "range_error_time_s": section.range_error_time_s,
        "broadcast_error_time_s": section.broadcast_error_time_s or None,
        "weighting": section.weighting,
        "cn0_reference_dbhz": section.cn0_reference_dbhz,
    }


def from_paths(
    rover: str | Path,
    base: str | Path | None = None,
    nav: Sequence[str | Path] = (),
    **kw: Any,
) -> RawGnss:
    """A :class:`RawGnss` from path strings."""
    return RawGnss(
        rover=Path(rover),
        base=Path(base) if base is not None else None,
        nav=tuple(Path(p) for p in nav),
        **kw,
    )


def from_section(section: GnssRawSection, base: Path) -> RawGnss:
    """The :class:`RawGnss` of a ``[gnss_raw]`` table, paths relative to ``base``."""
    return RawGnss(
        rover=base / section.rover,
        base=base / section.base if section.base else None,
        nav=tuple(base / p for p in section.nav),
        base_position=section.base_position,
        mode=section.mode,
        solution=section.solution,
        elevation_mask_deg=section.elevation_mask_deg,
        systems=section.systems,
        options=dict(section.options),
    )


def reading(cfg: ProcessConfig, pos: Path) -> ProcessConfig:
    """The config that reads the RTKLIB solution ``pos`` as its ``[input] gnss``."""
    assert cfg.input is not None
    inputs = cfg.input.model_copy(update={"gnss": str(pos), "gnss_format": "rtklib"})
    return cfg.model_copy(update={"input": inputs})


#: The cached solution and its record in an output folder.
CACHE_POS = "gnss.pos"
CACHE_JSON = "gnss_raw.json"


def cached_or_run(s: RawGnss, folder: Path, work: Path) -> tuple[Path, GnssSummary, bool]:
    """The GNSS solution of ``s``: the output folder's cached ``gnss.pos`` when its
    ``gnss_raw.json`` has the same content hash, else a new RTKLIB run into ``work``.
    Returns the .pos, its summary and whether it was reused."""
    for p in [s.rover, *([s.base] if s.base else []), *s.nav]:
        if not p.is_file():
            raise FileFormatError(p, "no such file")
    digest = content_hash(s)
    cached, record = folder / CACHE_POS, folder / CACHE_JSON
    if cached.is_file() and record.is_file():
        try:
            old = json.loads(record.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            old = {}
        if old.get("hash") == digest:
            try:
                summary = GnssSummary(**{**old["summary"], "pos": cached})
            except (KeyError, TypeError):
                pass  # a record of another layout: run RTKLIB again
            else:
                summary.gaps = [tuple(g) for g in summary.gaps]  # type: ignore[misc]
                return cached, summary, True
    pos = work / CACHE_POS
    return pos, run_rtklib(s, pos), False


def write_record(folder: Path, s: RawGnss, summary: GnssSummary) -> None:
    """``gnss_raw.json``: the content hash and the summary, beside the cached .pos."""
    from gnssins.io._util import atomic_file

    with atomic_file(folder / CACHE_JSON) as t:
        data = {"hash": content_hash(s), "summary": summary.to_json()}
        t.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
