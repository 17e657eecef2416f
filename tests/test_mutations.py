"""Seeded mutations of every reader's input and of the config (issue 34): a damaged disk
or a careless hand. The property: each mutated file is refused with one clean line
(gnssins' own error for the user's input, never an internal error, a traceback or a
signal) or accepted with what the reader promises (increasing finite times, positive
sigmas, ...); and nothing takes unbounded time (a watchdog ends the test run if a case
hangs). The accepted configs are also run through ``process`` on a small flight.

``GNSSINS_MUTATIONS`` sets the cases per reader: 40 by default (about 400 in ``make
test``), e.g. 400 for the slow run (about 4000)."""

from __future__ import annotations

import faulthandler
import math
import os
import random
import re
import struct
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from gnssins.config import load_config
from gnssins.errors import GnssinsError, InputError, InternalError
from gnssins.io._util import read_table
from gnssins.io.events import read_events
from gnssins.io.gnss import GnssPositions, read_rtklib_pos, write_rtklib_pos
from gnssins.io.imu import read_imu
from gnssins.io.timetag import HEADER_LEN, fit_ticks, read_timetag

# A numpy warning (overflow, invalid cast) is a reader working on a value it should
# have refused: it counts as a defect.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

CASES = int(os.environ.get("GNSSINS_MUTATIONS", "40"))
#: A case taking longer than this fails; one taking longer than HANG_S ends the run.
CASE_LIMIT_S = 20.0
HANG_S = 120.0
DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "rtklib-test"

#: Values a careless hand or a damaged disk puts where a number was.
HOSTILE = [
    "nan", "inf", "-inf", "1e300", "-1e300", "1e-300", "0", "-1", "-0", "2e9",
    "18446744073709551616", "true", "false", '"x"', "[]", "[[]]", "[1, 2]", "1e", "+",
    "0x10", "1_000", '"estimate"', "{}", "9" * 40,
]  # fmt: skip


def mutate(data: bytes, rng: random.Random) -> bytes:
    """One to three random edits: a byte changed, a range deleted or repeated, bytes
    inserted, a cut, a number replaced, two lines swapped, line ends changed."""
    out = bytearray(data)
    for _ in range(rng.randint(1, 3)):
        if not out:
            out += bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
            continue
        k = rng.randrange(len(out))
        kind = rng.randrange(9)
        if kind == 0:
            out[k] = rng.randrange(256)
        elif kind == 1:
            del out[k : k + rng.randint(1, 64)]
        elif kind == 2:
            n = rng.randint(1, 64)
            out[k:k] = out[k : k + n]
        elif kind == 3:
            out[k:k] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        elif kind == 4:
            del out[k:]
        elif kind == 5:
            numbers = list(re.finditer(rb"-?\d+(\.\d+)?(e-?\d+)?", bytes(out)))
            if numbers:
                m = rng.choice(numbers)
                out[m.start() : m.end()] = rng.choice(HOSTILE).encode()
        elif kind == 6:
            lines = bytes(out).split(b"\n")
            if len(lines) > 2:
                i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
                lines[i], lines[j] = lines[j], lines[i]
                out = bytearray(b"\n".join(lines))
        elif kind == 7:
            out = bytearray(bytes(out).replace(b"\n", rng.choice([b"\r\n", b"\r", b""])))
        else:
            out[k:k] = rng.choice([b",", b" ", b"\t", b"#", b"%", b"\x00", b"\xff", b"$G"])
    return bytes(out)


def check(name: str, k: int, call: Callable[[], object]) -> str:
    """Runs one case: "accepted" or "refused"; anything else fails the test, naming it."""
    faulthandler.dump_traceback_later(HANG_S, exit=True)
    t0 = time.perf_counter()
    try:
        call()
        outcome = "accepted"
    except InternalError as e:
        raise AssertionError(f"{name} case {k}: internal error: {e}") from e
    except GnssinsError as e:
        text = str(e)
        assert text.strip() and "\n" not in text, f"{name} case {k}: not one line: {text!r}"
        outcome = "refused"
    except Exception as e:  # any other exception is a defect of the reader
        raise AssertionError(f"{name} case {k}: {type(e).__name__}: {e}") from e
    finally:
        faulthandler.cancel_dump_traceback_later()
    elapsed = time.perf_counter() - t0
    assert elapsed < CASE_LIMIT_S, f"{name} case {k}: {elapsed:.1f} s"
    return outcome


def run_cases(name: str, seed: bytes, path: Path, read: Callable[[Path], object]) -> dict:
    rng = random.Random(f"{name}-{CASES}")
    seen = {"accepted": 0, "refused": 0}
    for k in range(CASES):
        path.write_bytes(mutate(seed, rng))
        seen[check(name, k, lambda: read(path))] += 1
    print(f"{name}: {seen}")
    return seen


def increasing_finite(t: np.ndarray) -> None:
    assert np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)


def test_event_text(tmp_path):
    seed = b"# exposures\n345600.125, IMG_0001.JPG\n345601.5 IMG_0002.JPG # late\n345602\n"

    def read(p: Path) -> None:
        ev = read_events(p, [])
        increasing_finite(ev.time_s)
        assert len(set(ev.names)) == len(ev.names) == ev.time_s.size

    run_cases("event text", seed, tmp_path / "ev.txt", read)


def pos_file(tmp_path: Path) -> bytes:
    n = 6
    g = GnssPositions(
        time_s=345600.0 + np.arange(n) * 0.25,
        lat_rad=np.full(n, 0.84),
        lon_rad=np.full(n, 0.28),
        height_m=np.full(n, 300.0),
        sd_neu_m=np.full((n, 3), 0.02),
        week=2400,
        quality=np.ones(n, dtype=int),
    )
    write_rtklib_pos(tmp_path / "seed.pos", g, week=2400)
    return (tmp_path / "seed.pos").read_bytes()


def test_rtklib_events_and_positions(tmp_path):
    seed = pos_file(tmp_path)

    def read_ev(p: Path) -> None:
        increasing_finite(read_events(p, []).time_s)

    def read_pos(p: Path) -> None:
        g = read_rtklib_pos(p)
        increasing_finite(g.time_s)
        assert np.all(g.sd_neu_m > 0) and np.all(np.abs(g.lat_rad) <= math.pi / 2)

    run_cases("rtklib events", seed, tmp_path / "e_events.pos", read_ev)
    run_cases("rtklib pos", seed, tmp_path / "g.pos", read_pos)


def tm2(count: int, tow_ms: int) -> bytes:
    from pyubx2 import GET, UBXMessage

    return UBXMessage(
        "TIM", "TIM-TM2", GET, ch=0, mode=1, run=1, newFallingEdge=0, timeBase=1, utc=0,
        time=1, newRisingEdge=1, count=count, wnR=2400, wnF=2400, towMsR=tow_ms,
        towSubMsR=250_000, towMsF=tow_ms + 1, towSubMsF=0, accEst=20,
    ).serialize()  # fmt: skip


def test_ublox_time_marks(tmp_path):
    real = (DATA / "ubx_20080526.ubx").read_bytes()[:3000] if DATA.is_dir() else b""
    seed = (
        tm2(1, 345_600_125) + real[:1500] + tm2(2, 345_601_125) + real[1500:] + tm2(3, 345_602_125)
    )

    def read(p: Path) -> None:
        increasing_finite(read_events(p, []).time_s)

    run_cases("u-blox", seed, tmp_path / "log.ubx", read)


def test_time_tags(tmp_path):
    lines = [f"{0.1 * i:.3f},{-0.2:.3f},{1.0:.3f},{50_000 + 10 * i}" for i in range(2000)]
    data = tmp_path / "imu.csv"
    data.write_text("\n".join(lines) + "\n", encoding="ascii")
    # A write every 10 ms (the sensor's rate), each holding one more line.
    ends = np.cumsum([len(s) + 1 for s in lines])
    recs = b"".join(struct.pack("<II", 10 * k + 7, int(ends[k])) for k in range(2000))
    head = b"TIMETAG RTKLIB demo5".ljust(HEADER_LEN - 4, b"\0") + struct.pack("<I", 123456)
    seed = head + struct.pack("<Id", 1_751_999_661, 0.854) + recs
    table = np.loadtxt(data, delimiter=",")
    ticks, numbers = table[:, 3], np.arange(1, 2001)

    def read(p: Path) -> None:
        fit = fit_ticks(read_timetag(p), data, numbers, ticks)
        assert abs(fit.c1 - 1) <= 0.01 and math.isfinite(fit.c0_ms)

    run_cases("time tag", seed, tmp_path / "imu.csv.tag", read)
    # The tagged log damaged instead, its tag whole.
    tag = tmp_path / "whole.tag"
    tag.write_bytes(seed)

    def read_log(p: Path) -> None:
        values, rows = read_table(p, delimiter=",")
        if values.shape[1] < 4:
            raise InputError("too few columns")  # the layout's check, in process
        fit = fit_ticks(read_timetag(tag), p, rows, values[:, 3])
        assert abs(fit.c1 - 1) <= 0.01 and math.isfinite(fit.c0_ms)

    run_cases("tagged log", data.read_bytes(), tmp_path / "log.csv", read_log)


def test_imu_text(tmp_path):
    rows = [f"{345600 + 0.01 * i:.3f} 1e-5 -2e-5 3e-6 0.001 -0.002 -0.0981" for i in range(300)]
    seed = ("\n".join(rows) + "\n").encode()

    def read(p: Path) -> None:
        imu = read_imu(p, fmt="kfgins")
        increasing_finite(imu[:, 0])

    run_cases("imu text", seed, tmp_path / "imu.txt", read)


def test_rinex_headers(tmp_path):
    if not DATA.is_dir():
        pytest.skip("the shared real recordings are not here")
    from gnssins.gnss.raw import read_rinex_header

    seed = b"".join((DATA / "07590920.05o").read_bytes().splitlines(keepends=True)[:80])

    def read(p: Path) -> None:
        h = read_rinex_header(p)
        assert h.first <= h.last

    run_cases("rinex header", seed, tmp_path / "r.05o", read)


CONFIG = """\
[input]
imu = "imu.npz"
gnss = "gnss.pos"
withhold_gnss_every_s = 0.0
gnss_sd_scale = 1.0

[imu_mounting]
rpy_deg = [0.0, 0.0, 0.0]
time_offset_s = 0.0

[filter]
zupt_interval_s = 0.2
static_intervals = []
store_memory_mb = 256.0
max_rejected_run = 25

[output]
rate_hz = 1.0
decimation = "auto"
report = false

[static_detection]
window_s = 1.0
"""


def core_args(path: Path) -> dict:
    """The config as the core gets it; ``to_core``'s refusals (a key left at "estimate",
    "given" without an attitude) are InputErrors there, as in ``process.run``."""
    cfg = load_config(path)
    try:
        return cfg.to_core()
    except ValueError as e:
        raise InputError(str(e)) from None


@pytest.fixture(scope="module")
def small_flight(tmp_path_factory):
    """A 280 s flight at 20 Hz (fewer epochs than a pass claims: the short-record path)."""
    from gnssins.sim import SimConfig, simulate, write_simulation

    d = tmp_path_factory.mktemp("mutation-flight")
    sim = simulate(SimConfig(duration_s=280.0, rest_s=40.0, imu_rate_hz=20.0, seed=11))
    write_simulation(sim, d, imu_format="npz", truth_rate_hz=1.0)
    return d


def test_config(small_flight):
    """Mutated configs: the loader refuses or accepts; every accepted one (up to a
    tenth of the cases) is then processed, and ends in a clean answer too."""
    from gnssins.run.process import process_file

    rng = random.Random(f"config-{CASES}")
    path = small_flight / "m.toml"
    seen = {"accepted": 0, "refused": 0, "processed": 0}
    for k in range(CASES * 2):
        text = CONFIG.encode()
        lines = text.split(b"\n")
        # Half the cases: one value replaced by a hostile one (the config's own mistakes).
        if rng.random() < 0.5:
            keyed = [i for i, x in enumerate(lines) if b" = " in x]
            i = rng.choice(keyed)
            lines[i] = lines[i].split(b" = ")[0] + b" = " + rng.choice(HOSTILE).encode()
            text = b"\n".join(lines)
        else:
            text = mutate(text, rng)
        path.write_bytes(text)
        outcome = check("config", k, lambda: core_args(path))
        seen[outcome] += 1
        if outcome == "accepted" and seen["processed"] < max(3, CASES // 10):
            out = small_flight / f"out{k}"
            done = check("config+process", k, lambda out=out: process_file(path, out))
            # A refused run leaves no output behind.
            assert done == "accepted" or not out.exists(), f"config case {k}: {out} left"
            seen["processed"] += 1
    print(f"config: {seen}")
