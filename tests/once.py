"""A command-line run shared by the tests that need the same one, across pytest-xdist's
worker processes: the first caller runs it, the others wait for it (a file lock, which
the kernel releases whatever ends the holder; the run itself has a time limit) and read
its output folder, exit code and output. The README's examples and the tests that check
the same commands' products run each expensive command once per session."""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: `gnssins demo` as the README shows it (tests/test_report.py checks its page).
DEMO = ("demo", "--out", "demo-out", "--duration", "1500", "--imu-rate", "100")
#: `gnssins tune` of the car from its file layout, as the README shows it
#: (tests/test_tune_real.py checks what it found).
CAR_TUNE = (
    "tune",
    "examples/car-drive0708/tune.toml",
    "--out",
    "car.tuned.toml",
    "--report",
    "car-tune",
    "--quiet",
)
#: `gnssins montecarlo` as the README shows it (tests/test_montecarlo.py checks it).
MONTECARLO = ("montecarlo", "--runs", "50", "--out", "mc", "--workers", "2", "--quiet")
#: The commands run once per session.
SHARED = (DEMO, CAR_TUNE, MONTECARLO)

#: No shared run may take longer (seconds): a hung one fails its callers instead.
TIME_LIMIT_S = 900.0


@dataclass(frozen=True)
class Run:
    """A finished shared run: the folder it ran in (its relative outputs are there)."""

    cwd: Path
    returncode: int
    stdout: str
    stderr: str


def run_once(factory: pytest.TempPathFactory, args: tuple[str, ...]) -> Run:
    """``gnssins *args`` run in a folder of its own with ``examples/`` beside it, once per
    test session whichever worker asks first."""
    base = factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    key = hashlib.sha256("\0".join(args).encode()).hexdigest()[:16]
    cwd = root / f"once-{key}"
    done = cwd / "run.json"
    with open(root / f"once-{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.is_file():
            # A holder that died left the folder without its run.json: run again in it.
            cwd.mkdir(exist_ok=True)
            if not (cwd / "examples").is_symlink():
                (cwd / "examples").symlink_to(ROOT / "examples")
            try:
                r = subprocess.run(
                    [sys.executable, "-m", "gnssins", *args],
                    cwd=cwd,
                    capture_output=True,
                    text=True,
                    timeout=TIME_LIMIT_S,
                )
                out = {"returncode": r.returncode, "stdout": r.stdout, "stderr": r.stderr}
            except subprocess.TimeoutExpired:
                out = {"returncode": -1, "stdout": "", "stderr": f"over {TIME_LIMIT_S} s"}
            done.write_text(json.dumps(out))
    return Run(cwd=cwd, **json.loads(done.read_text()))
