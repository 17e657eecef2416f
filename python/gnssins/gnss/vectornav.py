"""A VectorNav receiver's raw measurements (the VN-310's ``GNSS1::RawMeas``, logged as CSV
by INSTINCT, the University of Stuttgart's navigation framework) as RINEX 3.04
observations, for tight coupling and for RTKLIB.

The CSV has one header line; the columns ``GNSS1::RawMeas::Tow [s]``,
``GNSS1::RawMeas::Week`` and ``GNSS1::RawMeas::Satellites`` (or ``GNSS2::``) hold a
measurement epoch each, repeated on the rows until the next. The satellites column is one
bracketed group per signal, ``[sys|svId|freq|chan|slot|cno|9 flags|pr|cp|dp]``:

* ``sys``: 0 GPS, 1 SBAS, 2 Galileo, 3 BeiDou, 5 QZSS, 6 GLONASS (4, IMES, is skipped);
* ``freq``: the band. VectorNav's numbering is not what its recordings show (the
  instinct-tckf record has Galileo E5b as 7, the numbering INSTINCT's reader knows has 5),
  so the band of each system's ``freq`` code is the carrier frequency that the file's own
  phase-to-range ratios give (their median; the phase is the range in cycles to a few
  parts in 10^6), matched to the system's carriers within :data:`BAND_TOLERANCE`; where
  no signal of a code has a phase, the band is the documented one for L1, L2 and L5
  (:data:`DOCUMENTED_BANDS`), and other signals are left out (their count in a COMMENT
  line of the header);
* ``chan``: the tracking channel, RINEX's attribute letter (:data:`ATTRIBUTES`);
* the flags, in order: searching, tracking, time valid, code lock, phase lock, half-cycle
  ambiguity, half cycle subtracted, phase slip, pseudorange smoothed;
* ``pr`` m, ``cp`` cycles, ``dp`` Hz (positive approaching), ``cno`` dB-Hz.

Written: ``C`` with code lock, ``L`` with phase lock (loss-of-lock bit 0 at a slip, bit 1
while the half cycle is ambiguous), ``D`` while tracking, ``S`` from ``cno``; the epoch at
the measurements' own time of week (receiver time, as RINEX asks).
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from gnssins import _core
from gnssins.errors import FileFormatError
from gnssins.io._util import atomic_file

#: A column of satellites that marks a VectorNav raw-measurement CSV.
SATELLITES_COLUMNS = ("GNSS1::RawMeas::Satellites", "GNSS2::RawMeas::Satellites")
#: RINEX system letters by VectorNav ``sys``.
SYSTEMS = {0: "G", 1: "S", 2: "E", 3: "C", 5: "J", 6: "R"}
#: RINEX attribute letters by VectorNav ``chan`` (P, C/A, semi-codeless, Y, M, codeless,
#: Galileo A and B, I, Q, L2C M and L, the combined B+C / I+Q / M+L, Z-tracking, A+B+C).
ATTRIBUTES = {
    0: "P",
    1: "C",
    2: "D",
    3: "Y",
    4: "M",
    5: "N",
    6: "A",
    7: "B",
    8: "I",
    9: "Q",
    10: "S",
    11: "L",
    12: "X",
    13: "W",
    14: "Z",
}
#: Carrier frequencies (MHz) by system and RINEX band (RINEX 3.05, Table 4-13); GLONASS's
#: FDMA bands are 1602 + k 0.5625 and 1246 + k 0.4375 for k in -7..6.
CARRIERS_MHZ: dict[str, dict[str, float]] = {
    "G": {"1": 1575.42, "2": 1227.60, "5": 1176.45},
    "S": {"1": 1575.42, "5": 1176.45},
    "E": {"1": 1575.42, "5": 1176.45, "7": 1207.14, "8": 1191.795, "6": 1278.75},
    "C": {"2": 1561.098, "1": 1575.42, "5": 1176.45, "7": 1207.14, "8": 1191.795, "6": 1268.52},
    "J": {"1": 1575.42, "2": 1227.60, "5": 1176.45, "6": 1278.75},
}
#: The band of a frequency code whose signals have no carrier phase to tell it: the codes
#: of L1, L2 and L5, on which VectorNav's numbering and its recordings agree (BeiDou's
#: code 1 is B1I, RINEX band 2).
DOCUMENTED_BANDS = {1: "1", 2: "2", 3: "5"}
#: A phase-to-range ratio within this fraction of a carrier is that band (the nearest
#: distinct carriers, Galileo's E5b and E5, are 1.3 % apart; GLONASS's slots 0.035 %).
BAND_TOLERANCE = 2e-3
#: Fields of one signal.
_FIELDS = 18
_C = 299_792_458.0


def is_rawmeas_csv(path: Path) -> bool:
    """Whether ``path`` is a CSV whose header names a VectorNav raw-measurement column."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            first = f.readline(1 << 16)
    except OSError:
        return False
    return any(c in first for c in SATELLITES_COLUMNS)


def _band(system: str, mhz: float) -> str | None:
    """The RINEX band whose carrier ``mhz`` is, or None."""
    if system == "R":
        for band, base, step in (("1", 1602.0, 0.5625), ("2", 1246.0, 0.4375)):
            k = round((mhz - base) / step)
            if -7 <= k <= 6 and abs(mhz - (base + k * step)) < 0.25 * step:
                return band
        return None
    for band, f in CARRIERS_MHZ.get(system, {}).items():
        if abs(mhz / f - 1.0) < BAND_TOLERANCE:
            return band
    return None


Signal = tuple[int, int, int, int, int, int, list[int], float, float, float]


def _signals(text: str, path: Path, line: int) -> list[Signal]:
    """The signals of one satellites cell: sys, svId, freq, chan, slot, cno, the nine
    flags, pr, cp, dp."""
    text = text.strip()
    if not text:
        return []
    if not (text.startswith("[") and text.endswith("]")):
        raise FileFormatError(path, "satellites column: not [..][..] groups", line)
    out: list[Signal] = []
    for group in text[1:-1].split("]["):
        f = group.split("|")
        if len(f) != _FIELDS:
            raise FileFormatError(
                path, f"satellites column: a group of {len(f)} fields, not {_FIELDS}", line
            )
        try:
            ints = [int(x) for x in f[:15]]
            pr, cp, dp = (float(x) for x in f[15:])
        except ValueError:
            raise FileFormatError(
                path, f"satellites column: not a number in [{group}]", line
            ) from None
        out.append((*ints[:6], ints[6:15], pr, cp, dp))  # type: ignore[arg-type]
    return out


def read_rawmeas(path: Path) -> tuple[list[tuple[int, float, list[Signal]]], str]:
    """The measurement epochs of a VectorNav raw-measurement CSV (GPS week, time of week,
    signals), each once and in time order, and the receiver's column prefix."""
    with open(path, encoding="utf-8", errors="replace", newline="") as f:
        rows = csv.reader(f)
        try:
            header = next(rows)
        except StopIteration:
            raise FileFormatError(path, "empty") from None
        column = next((c for c in SATELLITES_COLUMNS if c in header), None)
        if column is None:
            raise FileFormatError(path, "no GNSS1::RawMeas::Satellites column", 1)
        prefix = column.split("::", 1)[0]
        try:
            i_sat = header.index(column)
            i_tow = header.index(f"{prefix}::RawMeas::Tow [s]")
            i_week = header.index(f"{prefix}::RawMeas::Week")
        except ValueError as e:
            raise FileFormatError(path, f"header: {e}", 1) from None
        epochs: dict[tuple[int, float], list[Signal]] = {}
        short: int | None = None
        for line, row in enumerate(rows, start=2):
            if short is not None:
                raise FileFormatError(path, f"{len(header)} fields expected", short)
            if not row or len(row) <= max(i_sat, i_tow, i_week):
                # A logger's last record may be cut short; any other is damage.
                short = line
                continue
            if not row[i_tow].strip():
                continue
            try:
                tow, week = float(row[i_tow]), int(row[i_week])
            except ValueError:
                raise FileFormatError(
                    path, "RawMeas time of week or week not a number", line
                ) from None
            if not (0.0 <= tow < 604800.0 and math.isfinite(tow)):
                raise FileFormatError(path, f"RawMeas time of week {tow} outside 0-604800 s", line)
            key = (week, round(tow, 6))
            if key not in epochs:
                epochs[key] = _signals(row[i_sat], path, line)
    if not epochs:
        raise FileFormatError(path, "no raw measurement epochs")
    return [(w, t, s) for (w, t), s in sorted(epochs.items())], prefix


def write_rinex(path: Path, out: Path) -> Path:
    """Writes the RINEX 3.04 observations of the VectorNav raw-measurement CSV ``path`` to
    ``out`` (whole or not at all) and returns ``out``."""
    epochs, prefix = read_rawmeas(path)
    ratios: dict[tuple[str, int], list[float]] = defaultdict(list)
    for _, _, sigs in epochs:
        for sys, _sv, freq, _chan, _slot, _cno, flags, pr, cp, _dp in sigs:
            if sys in SYSTEMS and flags[4] and pr > 0.0 and cp != 0.0:
                ratios[(SYSTEMS[sys], freq)].append(cp / pr * _C / 1e6)
    bands: dict[tuple[str, int], str] = {}
    for (system, freq), r in ratios.items():
        mhz = float(np.median(r))
        band = _band(system, mhz)
        if band is None:
            raise FileFormatError(
                path, f"system {system} frequency code {freq}: a carrier of {mhz:.3f} MHz"
            )
        bands[(system, freq)] = band
    for _, _, sigs in epochs:
        for sys, _sv, freq, *_ in sigs:
            key = (SYSTEMS.get(sys, ""), freq)
            if key[0] and key not in bands and freq in DOCUMENTED_BANDS:
                bands[key] = "2" if key == ("C", 1) else DOCUMENTED_BANDS[freq]
    # The signals each system has, by band and attribute, in a fixed order.
    signals: dict[str, list[str]] = defaultdict(list)
    for _, _, sigs in epochs:
        for sys, _sv, freq, chan, *_ in sigs:
            key = (SYSTEMS.get(sys, ""), freq)
            if key in bands and chan in ATTRIBUTES:
                code = bands[key] + ATTRIBUTES[chan]
                if code not in signals[key[0]]:
                    signals[key[0]].append(code)
    if not signals:
        raise FileFormatError(path, "no signal of a known band and channel")
    types = {s: [k + c for c in sorted(codes) for k in "CLDS"] for s, codes in signals.items()}
    rows: list[tuple[int, float, list[tuple[str, int, list[tuple[float, int, int] | None]]]]] = []
    left_out: dict[tuple[int, int], int] = defaultdict(int)
    for week, tow, sigs in epochs:
        sats: dict[tuple[str, int], list[tuple[float, int, int] | None]] = {}
        for sys, sv, freq, chan, _slot, cno, flags, pr, cp, dp in sigs:
            system = SYSTEMS.get(sys)
            if system is None or (system, freq) not in bands or chan not in ATTRIBUTES:
                left_out[(sys, freq)] += 1
                continue
            code = bands[(system, freq)] + ATTRIBUTES[chan]
            # RINEX numbers SBAS from PRN 100 and QZSS from PRN 192.
            number = sv - {"S": 100, "J": 192}.get(system, 0) if sv > 100 else sv
            values = sats.setdefault((system, number), [None] * len(types[system]))
            ssi = min(9, max(1, cno // 6)) if cno > 0 else 0
            lli = (1 if flags[7] else 0) | (2 if flags[5] else 0)
            for kind, value, have, flag in (
                ("C", pr, flags[3] and pr > 0.0, 0),
                ("L", cp, flags[4] and cp != 0.0, lli),
                ("D", dp, flags[1], 0),
                ("S", float(cno), cno > 0, 0),
            ):
                if have:
                    values[types[system].index(kind + code)] = (value, flag, ssi)
        rows.append((week, tow, [(s, n, v) for (s, n), v in sorted(sats.items()) if any(v)]))
    comments = [f"from {path.name[:54]}"] + [
        f"left out: {n} signals of sys {k} code {f}, band or channel unknown"
        for (k, f), n in sorted(left_out.items())
    ]
    text = _core.write_rinex_obs(
        sorted(types.items()), rows, None, "gnssins (VectorNav)", f"VECTORNAV {prefix}", comments
    )
    with atomic_file(out) as tmp:
        tmp.write_text(text, encoding="ascii")
    return out
