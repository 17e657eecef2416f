"""The bad-input corpus (tests/data/bad/, one defect per file): `gnssins process` refuses
each with one line naming the file and the line or the key, exit status 1, and leaves no
output behind. Also: short IMU gaps are bridged and reported."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gnssins.errors import FileFormatError
from gnssins.io.imu import MAX_BRIDGED_SAMPLES, ImuTextLayout, read_imu

BAD = Path(__file__).parent / "data" / "bad"

CASES = [
    ("imu_time_backwards", r"imu_time_backwards\.txt, line 50: time does not increase"),
    ("imu_duplicate_time", r"imu_duplicate_time\.txt, line 60: time does not increase"),
    ("imu_gap", r"imu_gap\.txt: gap of 0\.11 s .* before line 101 \(10 samples missing"),
    ("imu_nan", r"imu_nan\.txt, line 30: non-finite value"),
    ("imu_inf", r"imu_inf\.txt, line 45: non-finite value in field 6"),
    ("imu_columns", r"imu_columns\.txt, line 40: expected 7 fields, found 6"),
    ("imu_header_middle", r"imu_header_middle\.txt, line 80: not a number in field 1"),
    ("imu_truncated", r"imu_truncated\.npz: truncated or damaged \.npz file"),
    ("imu_empty", r"imu_empty\.txt: no data lines"),
    ("imu_degrees", r"imu_degrees\.txt: .*degrees given where radians are expected"),
    ("gnss_q_below_minimum", r"gnss_q_single\.pos: no epoch with Q <= 2 .*found Q=5"),
    ("config_unknown_key", r"config_unknown_key\.toml: \[filter\] innovation_gates: unknown key"),
    (
        "config_wrong_unit",
        r"config_wrong_unit\.toml: \[imu\] gyro_arw_rad_per_sqrt_h: unknown key "
        r"\(did you mean gyro_arw_deg_per_sqrt_h\?\)",
    ),
]


def gnssins(*args: str, console_script: bool = False) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).parent / "gnssins"
    cmd = [str(exe)] if console_script else [sys.executable, "-m", "gnssins"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True)


@pytest.mark.parametrize(("case", "message"), CASES, ids=[c for c, _ in CASES])
def test_each_defect_is_refused_in_one_line(case, message, tmp_path):
    out = tmp_path / "out"
    r = gnssins("process", str(BAD / f"{case}.toml"), "--out", str(out))
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert re.search(message, lines[0]), lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_the_console_script_refuses_alike(tmp_path):
    r = gnssins(
        "process", str(BAD / "imu_nan.toml"), "--out", str(tmp_path / "o"), console_script=True
    )
    assert r.returncode == 1 and "line 30: non-finite value" in r.stderr


def test_every_corpus_file_has_a_case():
    cases = {c for c, _ in CASES}
    assert {p.stem for p in BAD.glob("*.toml")} == cases


def test_short_gaps_are_bridged_and_reported(tmp_path):
    lines = (BAD / "imu.txt").read_text().splitlines()
    missing = MAX_BRIDGED_SAMPLES
    (tmp_path / "gap.txt").write_text("\n".join(lines[:100] + lines[100 + missing :]) + "\n")
    report: list[str] = []
    imu = read_imu(tmp_path / "gap.txt", report=report)
    full = read_imu(BAD / "imu.txt")
    assert imu.shape == full.shape
    np.testing.assert_allclose(imu[:, 0], full[:, 0], atol=1e-9)
    # At rest the bridged samples carry the neighbours' rate: the same increments (to the
    # time stamps' rounding: their spacing comes from the stamps).
    np.testing.assert_allclose(imu[:, 1:], full[:, 1:], rtol=1e-8, atol=1e-15)
    assert len(report) == 1 and f"bridged 1 gap of up to {missing} IMU samples" in report[0]


def test_a_gap_of_no_whole_number_of_intervals_keeps_every_rate(tmp_path):
    """A logger's 0.285 s gap at 50 Hz (14.26 intervals, the VN-310 record of
    shared/data): the bridged samples share the time before the sample after the gap, so
    every increment over its own interval is the rate at rest; a gap beyond 5 samples is
    bridged only within [input] imu_bridge_max_s, and refused naming the key otherwise."""
    rate_f, rate_w = np.array([0.3, -0.6, -9.78]), np.array([1e-4, -2e-4, 5e-5])
    t = np.concatenate([np.arange(100) * 0.02, 99 * 0.02 + 0.285 + np.arange(100) * 0.02])
    rows = [f"{x:.6f},{','.join(f'{v:g}' for v in (*rate_w, *rate_f))}" for x in t]
    path = tmp_path / "imu.csv"
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(FileFormatError, match=r"13 samples missing.*imu_bridge_max_s"):
        read_imu(path, "text", ImuTextLayout())
    imu = read_imu(path, "text", ImuTextLayout(), bridge_max_s=0.5)
    dt = np.diff(imu[:, 0])
    assert imu.shape[0] == 213 and dt.max() < 1.03 * 0.02
    np.testing.assert_allclose(imu[1:, 4:] / dt[:, None], np.tile(rate_f, (212, 1)), rtol=1e-6)
    np.testing.assert_allclose(imu[1:, 1:4] / dt[:, None], np.tile(rate_w, (212, 1)), rtol=1e-6)


def test_gaps_found_in_chunks_are_those_of_a_whole_diff(monkeypatch):
    import gnssins.io.imu as imu_io

    rng = np.random.default_rng(5)
    t = np.cumsum(np.where(rng.random(10_001) < 0.01, 0.03, 0.01))
    want = np.flatnonzero(np.diff(t) > 0.015)
    assert want.size > 50
    for chunk in (1, 7, 1000, 10_000, 1 << 18):
        monkeypatch.setattr(imu_io, "_INTERVAL_CHUNK", chunk)
        np.testing.assert_array_equal(imu_io._intervals_above(t, 0.015), want)
        assert imu_io._intervals_above(t[:1], 0.015).size == 0
        np.testing.assert_array_equal(imu_io._intervals_above(t[:2] * 2, 0.015), [0])


def test_many_gaps_make_one_note(tmp_path):
    lines = (BAD / "imu.txt").read_text().splitlines()
    kept = [s for i, s in enumerate(lines) if i < 5 or i % 10 != 0 or i > len(lines) - 5]
    (tmp_path / "gaps.txt").write_text("\n".join(kept) + "\n")
    report: list[str] = []
    read_imu(tmp_path / "gaps.txt", report=report)
    n = len(lines) - len(kept)
    assert len(report) == 1 and f"bridged {n} gaps of up to 1 IMU samples ({n} in all)" in report[0]


def test_partial_first_and_last_lines_are_left_out(tmp_path):
    """A logger that started and stopped mid-record: half a line at both ends, the last
    without its line end; one note each, the record otherwise as it is."""
    lines = (BAD / "imu.txt").read_text().splitlines()
    head, tail = lines[0][len(lines[0]) // 2 :], lines[-1][: len(lines[-1]) // 3]
    (tmp_path / "cut.txt").write_text("\n".join([head, *lines[1:-1], tail]))
    report: list[str] = []
    imu = read_imu(tmp_path / "cut.txt", report=report)
    full = read_imu(BAD / "imu.txt")
    np.testing.assert_array_equal(imu, full[1:-1])
    assert len(report) == 2
    assert "cut.txt, line 1: partial first record" in report[0]
    assert f"line {len(lines)}: partial last record" in report[1]
    # Damage in the middle is still refused, naming its line.
    lines[50] = lines[50][:20]
    (tmp_path / "mid.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(FileFormatError, match=r"mid\.txt, line 51: expected 7 fields"):
        read_imu(tmp_path / "mid.txt")


def test_imu_and_gnss_read_together_report_as_one_after_the_other(tmp_path):
    """The GNSS solution is read on a second thread while the IMU record is: the record's
    notes come through, and with both files damaged the IMU's error is the one raised."""
    from gnssins.config import load_config
    from gnssins.run.inputs import read_recording

    lines = (BAD / "imu.txt").read_text().splitlines()
    head = lines[0][len(lines[0]) // 2 :]
    (tmp_path / "cut.txt").write_text("\n".join([head, *lines[1:]]) + "\n")
    (tmp_path / "gnss.pos").write_bytes((BAD / "gnss.pos").read_bytes())
    (tmp_path / "bad.pos").write_bytes((BAD / "gnss_q_single.pos").read_bytes())
    cfg_path = tmp_path / "a.toml"
    cfg_path.write_text('[input]\nimu = "cut.txt"\ngnss = "gnss.pos"\n')
    rec = read_recording(load_config(cfg_path), cfg_path)
    assert rec.imu.shape[0] == len(lines) - 1 and rec.gnss.time_s.size > 0
    assert len(rec.notes) == 1 and "line 1: partial first record" in rec.notes[0]
    for imu, gnss, blamed in [
        ("imu_nan.txt", "bad.pos", "imu_nan.txt"),
        ("imu.txt", "bad.pos", "bad.pos"),
    ]:
        (tmp_path / imu).write_bytes((BAD / imu).read_bytes())
        cfg_path.write_text(f'[input]\nimu = "{imu}"\ngnss = "{gnss}"\ngnss_max_q = 2\n')
        with pytest.raises(FileFormatError, match=re.escape(blamed)):
            read_recording(load_config(cfg_path), cfg_path)
