"""The README's examples run: every `gnssins ...` line of its sh blocks, in order, in one
folder, and its Python block."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from .once import SHARED, run_once

README = Path(__file__).resolve().parents[1] / "README.md"


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


@pytest.mark.long(200)
def test_readme_cli_examples_run(tmp_path, tmp_path_factory):
    commands = [
        line.split("#")[0].strip()
        for block in blocks("sh")
        for line in block.splitlines()
        if line.startswith("gnssins ")
    ]
    assert len(commands) >= 3
    # The examples/ configurations read the shared real recordings beside the repository.
    (tmp_path / "examples").symlink_to(README.parent / "examples")
    shared = README.parent.parent / "shared" / "data" / "real"
    skipped: list[str] = []
    for c in commands:
        args = shlex.split(c)[1:]
        # Without the shared data the examples/ lines are skipped, and the lines that
        # read what a skipped line would have written.
        if not shared.is_dir() and ("examples/" in c or any(o in args for o in skipped)):
            skipped += [args[i + 1] for i, a in enumerate(args[:-1]) if a == "--out"]
            continue
        if tuple(args) in SHARED:
            # Run once for the tests that check its products too; its outputs linked here
            # (no later example writes into them).
            once = run_once(tmp_path_factory, tuple(args))
            assert once.returncode == 0, f"{c}: {once.stderr}"
            for i, a in enumerate(args[:-1]):
                if a in ("--out", "--report"):
                    (tmp_path / args[i + 1]).symlink_to(once.cwd / args[i + 1])
            continue
        r = subprocess.run(
            [sys.executable, "-m", "gnssins", *args], cwd=tmp_path, capture_output=True, text=True
        )
        assert r.returncode == 0, f"{c}: {r.stderr}"


def test_readme_python_example_runs():
    (code,) = blocks("python")
    namespace: dict[str, object] = {}
    exec(compile(code, str(README), "exec"), namespace)
    assert namespace["nav"].state.shape[1] == 10


def test_readme_pictures_exist():
    pictures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README.read_text())
    assert pictures
    for p in pictures:
        assert (README.parent / p).is_file(), p
