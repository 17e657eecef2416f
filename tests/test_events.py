"""Event files: the generic text, RTKLIB event output and u-blox TIM-TM2 time marks, and
bad files refused with the file and line."""

from __future__ import annotations

import numpy as np
import pytest
from pyubx2 import GET, UBXMessage, UBXReader

from gnssins.errors import FileFormatError
from gnssins.io.events import read_events, write_events
from gnssins.io.gnss import GnssPositions, write_rtklib_pos

REAL_UBX = "../shared/data/real/rtklib-test/ubx_20080526.ubx"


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
