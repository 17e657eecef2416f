"""Event files: the generic text, RTKLIB event output and u-blox TIM-TM2 time marks, and
bad files refused with the file and line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pyubx2 import GET, UBXMessage, UBXReader

from gnssins.errors import FileFormatError
from gnssins.io.events import read_events, write_events
from gnssins.io.gnss import GnssPositions, write_rtklib_pos

# Beside the checkout (not relative to the working directory), as the other real-data tests.
REAL_UBX = Path(__file__).resolve().parents[2] / "shared/data/real/rtklib-test/ubx_20080526.ubx"
needs_real_ubx = pytest.mark.skipif(
    not REAL_UBX.is_file(), reason="the shared real recordings are not here"
)


def test_text_events_with_names_comments_and_commas(tmp_path):
    p = tmp_path / "ev.txt"
    p.write_text("# exposures\n345600.125, IMG_0001.JPG\n\n345601.5 IMG_0002.JPG # late\n345602\n")
    ev = read_events(p)
    np.testing.assert_array_equal(ev.time_s, [345600.125, 345601.5, 345602.0])
    assert ev.names == ["IMG_0001.JPG", "IMG_0002.JPG", "3"] and ev.source == "text"


def test_written_events_read_back(tmp_path):
    t = 345600.0 + np.array([0.3141, 1.3141, 2.3141])
    write_events(tmp_path / "e.txt", t, ["a", "b", "c"])
    ev = read_events(tmp_path / "e.txt")
    np.testing.assert_allclose(ev.time_s, t, atol=1e-6)
    assert ev.names == ["a", "b", "c"]


def test_rtklib_event_output(tmp_path):
    n = 4
    g = GnssPositions(
        time_s=345600.0 + np.array([0.25, 1.75, 3.5, 9.0]),
        lat_rad=np.full(n, 0.84),
        lon_rad=np.full(n, 0.28),
        height_m=np.full(n, 300.0),
        sd_neu_m=np.full((n, 3), 0.02),
        week=2400,
        quality=np.ones(n, dtype=int),
    )
    write_rtklib_pos(tmp_path / "rover_events.pos", g, week=2400)
    ev = read_events(tmp_path / "rover_events.pos")
    assert ev.source == "rtklib" and ev.week == 2400
    np.testing.assert_allclose(ev.time_s, g.time_s, atol=1e-3)


def tm2(count, tow_ms, sub_ns, rising=1, valid=1, week=2400):
    return UBXMessage(
        "TIM",
        "TIM-TM2",
        GET,
        ch=0,
        mode=1,
        run=1,
        newFallingEdge=0,
        timeBase=1,
        utc=0,
        time=valid,
        newRisingEdge=rising,
        count=count,
        wnR=week,
        wnF=week,
        towMsR=tow_ms,
        towSubMsR=sub_ns,
        towMsF=tow_ms + 1,
        towSubMsF=0,
        accEst=20,
    ).serialize()


@needs_real_ubx
def test_ublox_time_marks_among_other_messages(tmp_path):
    # A real u-blox log (RTKLIB's test file, no time marks) with TIM-TM2 messages between
    # its messages; only new rising edges with a valid time count.
    with open(REAL_UBX, "rb") as f:
        real = [raw for raw, _ in UBXReader(f, protfilter=2)][:40]
    blob = (
        b"".join(real[:10])
        + tm2(1, 345_600_125, 250_000)
        + b"".join(real[10:25])
        + tm2(2, 345_601_125, 500_000)
        + tm2(3, 345_602_125, 0, rising=0)
        + tm2(4, 345_603_125, 0, valid=0)
        + b"".join(real[25:])
        + tm2(5, 345_604_125, 125)
    )
    p = tmp_path / "log.ubx"
    p.write_bytes(blob)
    ev = read_events(p)
    assert ev.source == "ubx" and ev.week == 2400
    np.testing.assert_allclose(ev.time_s, [345600.12525, 345601.1255, 345604.125000125], atol=1e-9)
    assert ev.names == ["0-1", "0-2", "0-5"]


@needs_real_ubx
def test_ublox_log_without_time_marks_is_refused():
    with pytest.raises(FileFormatError, match="no TIM-TM2 time marks"):
        read_events(REAL_UBX)


@pytest.mark.parametrize(
    "text, message",
    [
        ("345600.0\n345599.0\n", "line 2"),
        ("345600.0\nabc\n", "not a GPS time: 'abc'"),
        ("# nothing\n", "no events"),
        ("-5.0\n", "out of range"),
    ],
)
def test_bad_event_files_name_the_line(tmp_path, text, message):
    p = tmp_path / "ev.txt"
    p.write_text(text)
    with pytest.raises(FileFormatError, match=message) as e:
        read_events(p)
    assert str(p) in str(e.value)


@pytest.mark.parametrize(
    "text, message",
    [
        (",\n", "no events"),
        ("345600.0\n , \n345601.0\n", None),
        ("345660.5 a 345661.5 b\n", r"line 1: 4 fields: an event line holds a GPS time"),
        ("345600.0 a\n345601.0 b\n345602.0 a\n", r"line 3: event name 'a' also on line 1"),
        ("345600.0 2\n345601.0\n", r"line 2: event name '2' also on line 1"),
        ("345600.0\n345601.0\n\u00e9 x\n", r"line 3: not a GPS time: '\u00e9'"),
    ],
)
def test_event_text_refuses_extra_fields_and_duplicate_names(tmp_path, text, message):
    p = tmp_path / "ev.txt"
    p.write_text(text)
    if message is None:
        assert len(read_events(p)) == 2
        return
    with pytest.raises(FileFormatError, match=message):
        read_events(p)


def test_a_cut_last_event_line_is_left_out_with_a_note(tmp_path):
    p = tmp_path / "ev.txt"
    p.write_bytes(b"345660.5 a\r\n345661.5 b\r\n345662.")
    notes: list[str] = []
    ev = read_events(p, notes)
    assert ev.names == ["a", "b"]
    assert notes == ["ev.txt, line 3: partial last line (no line end), left out"]
    # A whole last line without its line end is cut all the same (a logger cannot tell).
    p.write_bytes(b"345660.5 a\n345661.5 b # comment")
    notes.clear()
    assert read_events(p, notes).names == ["a"] and len(notes) == 1
    # With its line end: every event.
    p.write_bytes(b"345660.5 a\n345661.5 b\n")
    notes.clear()
    assert read_events(p, notes).names == ["a", "b"] and notes == []


def test_a_million_text_events_read_at_once(tmp_path):
    # Plain files go by the byte counts (fast path), odd ones line by line: the same
    # events either way.
    t = 345_600.0 + 0.25 * np.arange(1_000_000)
    p = tmp_path / "many.txt"
    write_events(p, t, [f"IMG_{k:07d}" for k in range(t.size)])
    ev = read_events(p)
    np.testing.assert_allclose(ev.time_s, t, atol=1e-6)
    assert ev.names[0] == "IMG_0000000" and ev.names[-1] == "IMG_0999999"
    small = tmp_path / "odd.txt"
    small.write_text("345600.0 a\r\n345601.0\t b\x0b\n345602.0\n")
    assert read_events(small).names == ["a", "b", "3"]


def test_ublox_marks_in_utc_damaged_or_beyond_range_are_handled(tmp_path):
    def utc_mark(count, tow_ms, base):
        m = UBXReader.parse(tm2(count, tow_ms, 0))
        raw = bytearray(m.serialize())
        flags = raw[7] & ~0x18 | (base << 3)
        raw[7] = flags
        return _fixed_checksum(raw)

    good = tm2(1, 345_600_000, 0)
    bad_sum = bytearray(tm2(2, 345_601_000, 0))
    bad_sum[-1] ^= 0xFF
    bad_len = bytearray(tm2(3, 345_602_000, 0))
    bad_len[4] = 29
    empty = _fixed_checksum(bytearray(b"\xb5\x62\x0d\x03\x00\x00\x00\x00"))
    beyond = tm2(4, 345_603_000, 1_000_000)
    blob = (
        good
        + bytes(bad_sum)
        + b"$G\xff\xfe"
        + bytes(bad_len)
        + empty
        + beyond
        + utc_mark(5, 345_604_000, 2)
        + tm2(6, 345_625_000, 0)[:20]
    )
    p = tmp_path / "marks.ubx"
    p.write_bytes(blob)
    notes: list[str] = []
    ev = read_events(p, notes)
    # The UTC mark 18 s later in GPS time (leap seconds of 2026).
    np.testing.assert_allclose(ev.time_s, [345_600.0, 345_622.0], atol=1e-9)
    assert ev.names == ["0-1", "0-5"]
    assert "4 damaged TIM-TM2 messages" in notes[0] and "1 with a time beyond" in notes[0]
    assert "1 time marks in UTC" in notes[1]
    # Marks in the receiver's own time: refused with the reason.
    p.write_bytes(good + utc_mark(7, 345_605_000, 0))
    with pytest.raises(FileFormatError, match="receiver's local time, not GNSS time or UTC"):
        read_events(p)


def _fixed_checksum(raw: bytearray) -> bytes:
    """``raw`` with its UBX checksum made right again."""
    a = b = 0
    for x in raw[2:-2]:
        a = (a + x) & 0xFF
        b = (b + a) & 0xFF
    raw[-2], raw[-1] = a, b
    return bytes(raw)
