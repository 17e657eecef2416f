"""Helpers shared by the readers and writers."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from gnssins import _core
from gnssins.errors import FileFormatError


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yields a temporary path next to ``path``; moves it into place only on success."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    os.close(fd)
    # mkstemp creates the file private (0600); give it the permissions of a plain open().
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        yield Path(tmp)
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_csv(
    path: str | os.PathLike[str],
    table: np.ndarray,
    formats: list[str],
    header: str,
    labels: list[str] | None = None,
) -> None:
    """Writes a numeric table as comma-separated text after its ``header`` line(s), by the
    core (a few times faster than ``np.savetxt``); ``formats`` printf-style per column,
    ``"%.6f"``, ``"%.3e"`` or ``"%.6g"``, or ``"%s"`` for a column of indices into
    ``labels`` (the label is written). Atomic, as :func:`atomic_file`."""
    core = []
    for f in formats:
        if f == "%s":
            core.append("l")
            continue
        if not (f.startswith("%.") and f[-1] in "feg" and f[2:-1].isdigit()):
            raise ValueError(f"write_csv: format {f!r} is not %.Nf, %.Ne, %.Ng or %s")
        core.append(f"{f[-1]}{f[2:-1]}")
    with atomic_file(path) as tmp:
        _core.write_table(
            tmp, np.ascontiguousarray(table, dtype=float), core, ",", header, list(labels or [])
        )


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yields a temporary folder; on success its files move into ``path`` (created if
    needed), on failure it is removed and ``path`` is left as it was."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        yield tmp
        target.mkdir(parents=True, exist_ok=True)
        for item in tmp.iterdir():
            dest = target / item.name
            if item.is_dir() and dest.is_dir():
                # A folder of the products (plots/): the new one replaces the old one.
                shutil.rmtree(dest)
            os.replace(item, dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def read_text(path: str | os.PathLike[str], hint: str = "") -> str:
    """A text file's contents (UTF-8), or a one-line error naming the file and the line
    of the first byte that is not UTF-8 (``hint`` added to it)."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such file")
    raw = p.read_bytes()
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        why = f"not UTF-8 text ({e.reason} at byte {e.start}{hint})"
        raise FileFormatError(p, why, line) from None


def read_lines(path: str | os.PathLike[str]) -> list[str]:
    """All lines of a text file, or a one-line error naming it (:func:`read_text`)."""
    return read_text(path).splitlines()


def parse_numeric_rows(
    path: object, lines: list[tuple[int, str]], ncols: int, sep: str | None = None
) -> np.ndarray:
    """Parses ``(line_number, text)`` pairs into an (n, ncols) float array; names the
    first line with the wrong number of fields or a value that is not a finite number."""
    out = np.empty((len(lines), ncols))
    for i, (lineno, text) in enumerate(lines):
        fields = text.split(sep)
        if len(fields) != ncols:
            raise FileFormatError(path, f"expected {ncols} fields, found {len(fields)}", lineno)
        try:
            out[i] = [float(f) for f in fields]
        except ValueError:
            bad = next(f for f in fields if not _is_float(f))
            raise FileFormatError(path, f"not a number: {bad!r}", lineno) from None
        if not np.all(np.isfinite(out[i])):
            raise FileFormatError(path, "non-finite value", lineno)
    return out


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def check_increasing(path: object, time: np.ndarray, linenos: np.ndarray | None = None) -> None:
    """Refuses time stamps that do not increase strictly, naming the line."""
    bad = np.flatnonzero(np.diff(time) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        line = int(linenos[i]) if linenos is not None else None
        raise FileFormatError(
            path,
            f"time does not increase ({float(time[i - 1])!r} s then {float(time[i])!r} s)",
            line,
        )


def read_table(
    path: str | os.PathLike[str],
    columns: int | None = None,
    delimiter: str | None = None,
    skip_lines: int = 0,
    comments: str = "#%",
    notes: list[str] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A numeric text table read fast by the core: the (n, m) values and the line number
    of every row. A partial first or last record (a logger started or stopped mid-line)
    is left out with a line in ``notes``; other refusals (missing file, wrong field count,
    not a number, NaN/inf, no data) name the file and the line."""
    p = Path(path)
    if not p.is_file():
        raise FileFormatError(p, "no such file")
    try:
        values, lines, dropped = _core.read_table(p, delimiter, skip_lines, comments, columns)
    except _core.TableError as e:
        line, message = e.args
        raise FileFormatError(p, message, int(line) or None) from None
    if notes is not None:
        notes.extend(f"{p.name}, line {line}: {why}, left out" for line, why in dropped)
    return values, lines


def read_laid_out_table(
    path: Path,
    columns: list[int],
    delimiter: str | None,
    skip_lines: int,
    notes: list[str] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """A generic text table (:func:`read_table`) whose layout uses the 1-based
    ``columns``; refuses a file that lacks one of them, naming its first data line."""
    a, lines = read_table(path, delimiter=delimiter, skip_lines=skip_lines, notes=notes)
    if min(columns) < 1 or max(columns) > a.shape[1]:
        raise FileFormatError(
            path,
            f"the layout uses columns {sorted(set(columns))} but the file has {a.shape[1]}",
            int(lines[0]),
        )
    return a, lines
