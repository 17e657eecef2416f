"""RTKLIB time-tag files: a synthetic log with known latency and clock drift is mapped
back to GPS time; bad files are refused with the file named; the car recording's tag
(when the shared data is there) fits with millisecond jitter."""

from __future__ import annotations

import dataclasses
import datetime as dt
import struct
from pathlib import Path

import numpy as np
import pytest

from gnssins.errors import FileFormatError
from gnssins.io._util import read_table
from gnssins.io.gnss import datetime_to_gps
from gnssins.io.timetag import HEADER_LEN, fit_ticks, read_timetag

CAR = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "rtklibexplorer-drive0708"


def write_log(folder: Path, crlf_counted: bool) -> tuple[Path, Path, np.ndarray, float]:
    """A 10 min 100 Hz sensor log (tick in the last column) and its tag: the logger writes every
    15 ms what has arrived, 4-9 ms after the sample; the sensor clock runs 20 ppm fast."""
    rng = np.random.default_rng(4)
    n = 60_000
    tick = 50_000 + 10 * np.arange(n)  # sensor ms
    true_ms = (tick - tick[0]) / (1 + 20e-6) + 120.0  # logger ms since start of sample 0
    lines = [f"{0.1 * i:.3f},{-0.2:.3f},{1.0:.3f},{int(k)}" for i, k in enumerate(tick)]
    data = folder / "imu.csv"
    data.write_text("\n".join(lines) + "\n", encoding="ascii")
    ends = np.cumsum([len(s) + (2 if crlf_counted else 1) for s in lines])
    arrive = true_ms + rng.uniform(4.0, 9.0, n)
    recs = []
    for w in np.arange(0.0, arrive[-1] + 15.0, 15.0):
        k = int(np.searchsorted(arrive, w, side="right"))
        if k:
            recs.append((int(w), int(ends[k - 1])))
    start = dt.datetime(2025, 7, 8, 19, 34, 21, 854000)
    seconds = (start - dt.datetime(1970, 1, 1)).total_seconds()
    head = b"TIMETAG RTKLIB demo5".ljust(HEADER_LEN - 4, b"\0") + struct.pack("<I", 123456)
    body = struct.pack("<Id", int(seconds), seconds - int(seconds))
    body += b"".join(struct.pack("<II", a, b) for a, b in recs)
    tag = folder / "imu.csv.tag"
    tag.write_bytes(head + body)
    _, tow = datetime_to_gps(start)
    return data, tag, tow + true_ms / 1000.0, tow


@pytest.mark.parametrize("crlf", [False, True])
def test_synthetic_log_maps_to_gps_time(tmp_path, crlf):
    data, tag_path, true_t, tow0 = write_log(tmp_path, crlf)
    tag = read_timetag(tag_path)
    assert tag.version == "demo5" and tag.tick_start_ms == 123456
    assert tag.start_tow_s == pytest.approx(tow0, abs=1e-6)
    a, lines = read_table(data, delimiter=",")
    fit = fit_ticks(tag, data, lines, a[:, 3])
    assert fit.crlf == crlf
    err = fit(a[:, 3]) - true_t
    print(f"clock {fit.c1 - 1:+.2e}, jitter {fit.rms_ms:.2f} ms, offset {err.mean() * 1000:.2f} ms")
    # The sensor clock rate is found; what remains is the mean latency (4-9 ms, write
    # every 15 ms: about 13 ms) as a constant.
    assert fit.c1 - 1.0 == pytest.approx(-20e-6, abs=2e-6)
    assert np.ptp(err) < 0.002 and 0.005 < err.mean() < 0.020


def test_crlf_log_without_last_line_end_and_cut_partial_line(tmp_path):
    """A CRLF-logged file converted to LF whose last line lost its line end; and one whose
    last (partial) line was cut off: both fit as the whole file does."""
    data, tag_path, true_t, _ = write_log(tmp_path, True)
    tag = read_timetag(tag_path)
    text = data.read_text()
    for name, body in (
        ("noeol.csv", text.rstrip("\n")),
        ("cut.csv", text[: text.rindex("\n", 0, -1) + 1]),
    ):
        f = tmp_path / name
        f.write_text(body)
        a, lines = read_table(f, delimiter=",")
        fit = fit_ticks(tag, f, lines, a[:, 3])
        assert fit.crlf, name
        err = fit(a[:, 3]) - true_t[: a.shape[0]]
        assert np.ptp(err) < 0.002 and 0.005 < err.mean() < 0.020, name


def test_bad_tag_files_are_refused(tmp_path):
    f = tmp_path / "x.tag"
    f.write_bytes(b"not a tag file at all, just some bytes" * 3)
    with pytest.raises(FileFormatError, match=r"x\.tag: not an RTKLIB time-tag file"):
        read_timetag(f)
    data, tag_path, _, _ = write_log(tmp_path, False)
    b = tag_path.read_bytes()
    f.write_bytes(b[:-3])
    with pytest.raises(FileFormatError, match="truncated"):
        read_timetag(f)
    with pytest.raises(FileFormatError, match="no such file"):
        read_timetag(tmp_path / "missing.tag")
    # A data file shorter than its tag says.
    short = tmp_path / "short.csv"
    short.write_text("\n".join(data.read_text().splitlines()[:100]) + "\n")
    a, lines = read_table(short, delimiter=",")
    with pytest.raises(FileFormatError, match=r"short\.csv: shorter"):
        fit_ticks(read_timetag(tag_path), short, lines, a[:, 3])


@pytest.mark.parametrize("fraction", [float("nan"), float("inf"), 1e12, -0.5])
def test_a_tag_whose_start_fraction_is_no_fraction_is_refused(tmp_path, fraction):
    _, tag_path, _, _ = write_log(tmp_path, False)
    b = bytearray(tag_path.read_bytes())
    b[HEADER_LEN + 4 : HEADER_LEN + 12] = struct.pack("<d", fraction)
    tag_path.write_bytes(bytes(b))
    with pytest.raises(FileFormatError, match=r"imu\.csv\.tag: start time fraction .* 68-75"):
        read_timetag(tag_path)


def test_a_tag_whose_fit_is_nonsense_is_named(tmp_path):
    """A clock running at twice the rate (the wrong tick unit), or records scattered by
    hours (another log's tag): refused naming the tag file, not used."""
    data, tag_path, _, _ = write_log(tmp_path, False)
    tag = read_timetag(tag_path)
    a, lines = read_table(data, delimiter=",")
    with pytest.raises(FileFormatError, match=r"imu\.csv\.tag: .*clock rate -5\.00e-01"):
        fit_ticks(tag, data, lines, 2.0 * a[:, 3])
    rng = np.random.default_rng(1)
    shuffled = dataclasses.replace(tag, ms=np.sort(rng.uniform(0, 6 * 3600e3, tag.ms.size)))
    with pytest.raises(FileFormatError, match=r"imu\.csv\.tag: .*jitter .* not this log's tag"):
        fit_ticks(shuffled, data, lines, a[:, 3])


@pytest.mark.skipif(not CAR.is_dir(), reason="shared real data not present")
def test_the_car_recording_tag():
    tag = read_timetag(CAR / "imu_1934.csv.tag")
    assert tag.version == "demo5" and tag.week == 2374
    a, lines = read_table(CAR / "imu_1934.csv", delimiter=",")
    fit = fit_ticks(tag, CAR / "imu_1934.csv", lines, a[:, 6])
    print(fit)
    # Written on Windows (CRLF), converted to LF; 13 ppm clock difference, ms jitter.
    assert fit.crlf and abs(fit.c1 - 1.0) < 5e-5 and fit.rms_ms < 5.0
    t = fit(a[:, 6])
    assert t[0] == pytest.approx(243261.99, abs=0.05) and t[-1] - t[0] == pytest.approx(
        548.6, abs=0.1
    )
