"""``gnssins batch``: many flights, each an independent ``process`` run, on the
distributed engine (:mod:`gnssins.engine`).

Each flight runs as one task on a worker: ``process`` writes into a staging folder beside
the flight's output folder, then ``batch.json`` (the row and the content hash of config
and inputs) goes in last and the staging folder replaces the output folder by a rename.
So a flight's folder is either the previous one or the new complete one; a worker killed
mid-flight leaves only a staging folder, which the retry (Dask reschedules the task on
another worker) and the end of the batch remove. A re-run skips every flight whose folder
holds a ``batch.json`` with the same hash: an interrupted batch resumes.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import shutil
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gnssins import engine
from gnssins.config import load_config
from gnssins.errors import GnssinsError, InputError
from gnssins.io._util import atomic_file

#: The finished-flight marker in each output folder.
MARKER = "batch.json"
#: Columns of results.csv, in order.
COLUMNS = (
    "flight",
    "status",
    "verdict",
    "gnss_used",
    "gnss_rejected",
    "separation_rms_m",
    "wall_s",
    "output",
    "message",
)
#: Statuses of a row: processed now, found finished, refused or broken.
OK, DONE, FAILED = "ok", "done earlier", "failed"
_STAGE = ".batch-"
_TRASH = ".old-"
_CHUNK = 1 << 20


@dataclass(frozen=True)
class Flight:
    """One config of the batch: its place in the list, name, config file, output folder
    and content hash."""

    index: int
    name: str
    config: Path
    out: Path
    digest: str


def inputs_digest(config_path: Path) -> str:
    """A content hash of a flight: the gnssins version, the config file and every input
    file it names (read in full, so a changed file is seen whatever its time stamp)."""
    from importlib.metadata import version

    cfg = load_config(config_path)
    h = hashlib.blake2b(digest_size=20)
    h.update(version("gnssins").encode())
    h.update(config_path.read_bytes())
    base = config_path.resolve().parent
    named: list[tuple[str, str]] = []
    if cfg.input is not None:
        named += sorted((k, v) for k, v in cfg.input.model_dump().items() if isinstance(v, str))
    if cfg.gnss_raw is not None:
        # The raw GNSS observations that RTKLIB turns into the solution.
        r = cfg.gnss_raw
        named += [("rover", r.rover), ("base", r.base or ""), *(("nav", n) for n in r.nav)]
    for key, value in named:
        p = base / value
        if value and p.is_file():
            h.update(key.encode())
            with p.open("rb") as f:
                while chunk := f.read(_CHUNK):
                    h.update(chunk)
    return h.hexdigest()


Rows = dict[int, dict[str, Any]]


def plan(configs: list[str], out_root: str | None) -> tuple[list[Flight], Rows]:
    """The flights of ``configs`` and the rows (by place in the list) of those refused
    before they run (a config that does not load). With ``out_root`` each flight's folder
    is ``out_root/<config file stem>``, else the config's ``[output] dir``; two flights
    writing into one folder are refused."""
    flights: list[Flight] = []
    refused: Rows = {}
    for i, c in enumerate(configs):
        path = Path(c)
        try:
            cfg = load_config(path)
            digest = inputs_digest(path)
        except (GnssinsError, OSError) as e:
            refused[i] = row(path.stem, FAILED, message=str(e))
            continue
        out = (
            Path(out_root) / path.stem
            if out_root is not None
            else path.resolve().parent / cfg.output.dir
        )
        for f in flights:
            if f.out.resolve() == out.resolve():
                raise InputError(f"{c}: writes into {out}, as {f.config} does")
        flights.append(Flight(i, path.stem, path, out, digest))
    return flights, refused


def row(flight: str, status: str, **fields: Any) -> dict[str, Any]:
    """A results row with every column (empty where not known)."""
    out: dict[str, Any] = dict.fromkeys(COLUMNS, "")
    out.update(flight=flight, status=status, **fields)
    return out


def finished(f: Flight) -> dict[str, Any] | None:
    """The row of a finished run of this flight with the same content hash, if any."""
    try:
        data = json.loads((f.out / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("digest") != f.digest:
        return None
    r = data.get("row")
    return {**r, "status": DONE} if isinstance(r, dict) else None


def _remove_leftovers(out: Path) -> None:
    """Staging and replaced folders of earlier attempts at ``out`` (and the temporary
    folders ``process`` makes inside a staging folder's parent)."""
    if not out.parent.is_dir():
        return
    mine = (f"{out.name}{_STAGE}", f"{out.name}{_TRASH}")
    for p in out.parent.iterdir():
        if p.name.startswith(".") and p.name.lstrip(".").startswith(mine):
            shutil.rmtree(p, ignore_errors=True)


def run_flight(name: str, config: str, out: str, digest: str) -> dict[str, Any]:
    """One flight on a worker: ``process`` into a staging folder, the marker, the swap.
    Returns its row; a flight that cannot be processed returns a failed row with the
    one-line message (it is not retried: the same input fails the same way)."""
    from gnssins.run.measurements import RANGE_KINDS
    from gnssins.run.process import measurement_counts, process_file, separation_stats

    t0 = time.perf_counter()
    target = Path(out)
    target.parent.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(target)
    tag = uuid.uuid4().hex[:8]
    stage = target.parent / f".{target.name}{_STAGE}{tag}"
    try:
        result, _ = process_file(config, stage)
    except (GnssinsError, OSError) as e:
        shutil.rmtree(stage, ignore_errors=True)
        return row(name, FAILED, output=str(target), message=str(e), wall_s=_wall(t0))
    except Exception as e:  # a bug: still this flight's own line, the others go on
        shutil.rmtree(stage, ignore_errors=True)
        msg = f"internal error: {type(e).__name__}: {e}"
        return row(name, FAILED, output=str(target), message=msg, wall_s=_wall(t0))
    # The GNSS measurements the filter took: positions, or with tight coupling the
    # satellites' pseudoranges, range rates and carrier phase differences.
    counts = measurement_counts(result.innovations)
    gnss = {
        k: sum(counts[name][k] for name in ("gnss_position", *RANGE_KINDS) if name in counts)
        for k in ("used", "rejected")
    }
    sep = result.separation()
    sep_rms = "" if sep is None else round(separation_stats(sep)["horizontal_m"]["rms"], 4)
    v = result.verdict
    r = row(
        name,
        OK,
        verdict="" if v is None else v.level,
        gnss_used=gnss["used"],
        gnss_rejected=gnss["rejected"],
        separation_rms_m=sep_rms,
        output=str(target),
        message="" if v is None or v.level == "pass" else v.line(),
    )
    r["wall_s"] = _wall(t0)
    with atomic_file(stage / MARKER) as t:
        t.write_text(json.dumps({"digest": digest, "row": r}, indent=2) + "\n", encoding="utf-8")
    old = target.parent / f".{target.name}{_TRASH}{tag}"
    if target.exists():
        os.replace(target, old)
    os.replace(stage, target)
    shutil.rmtree(old, ignore_errors=True)
    return r


def _wall(t0: float) -> float:
    return round(time.perf_counter() - t0, 2)


def run_batch(
    configs: list[str],
    out_root: str | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[dict[str, Any], int, int], object] | None = None,
) -> list[dict[str, Any]]:
    """Runs the flights of ``configs`` on the engine (a local cluster of ``workers``
    processes, or the cluster at ``scheduler``); returns one row per config, in the
    order given. ``progress(row, done, total)`` after each flight."""
    from distributed import as_completed

    flights, rows = plan(configs, out_root)
    todo = []
    for f in flights:
        done = finished(f)
        if done is not None:
            rows[f.index] = done
        else:
            todo.append(f)
    total = len(configs)
    for r in rows.values():
        if progress:
            progress(r, len(rows), total)
    if todo:
        with engine.client(workers, scheduler) as c:
            futures = {
                c.submit(
                    run_flight,
                    f.name,
                    # Absolute: a worker elsewhere (or in another folder) sees the same.
                    str(f.config.resolve()),
                    str(f.out.resolve()),
                    f.digest,
                    key=f"gnssins-flight-{f.name}-{f.digest[:16]}",
                    pure=False,
                ): f
                for f in todo
            }
            for fut in as_completed(futures):
                f = futures[fut]
                try:
                    r = fut.result()
                except Exception as e:  # the engine gave up (e.g. workers kept dying)
                    r = row(f.name, FAILED, output=str(f.out), message=f"{type(e).__name__}: {e}")
                rows[f.index] = r
                if progress:
                    progress(r, len(rows), total)
    for f in flights:
        _remove_leftovers(f.out)
    return [rows[i] for i in range(len(configs))]


def write_results(rows: list[dict[str, Any]], folder: str | Path) -> tuple[Path, Path]:
    """results.csv and results.json of a batch in ``folder``."""
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(COLUMNS), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    with atomic_file(d / "results.csv") as t:
        t.write_text(buf.getvalue(), encoding="utf-8")
    with atomic_file(d / "results.json") as t:
        t.write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return d / "results.csv", d / "results.json"


def exit_status(rows: list[dict[str, Any]]) -> int:
    """1 if a flight failed, else 3 if a verdict failed, else 0."""
    from gnssins.errors import EXIT_FAILED

    if any(r["status"] == FAILED for r in rows):
        return 1
    if any(r.get("verdict") == "failed" for r in rows):
        return EXIT_FAILED
    return 0
