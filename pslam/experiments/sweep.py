"""Running a sweep: the grid of a spec, cell by cell on an executor, into one results file.

Storage model: ``OUT/results.jsonl``, one JSON object a line, only ever appended to:

* ``{"type": "start", "spec", "code_version", "executor", "cells", "todo", "time"}`` each time a
  sweep (or a resume of it) starts;
* ``{"type": "cell", "key", "task", "cell", "point", "seed", "status": "ok" | "error", "result" |
  "error" + "traceback", "seconds", "worker", "worker_rss_mb", "code_version", "time"}`` per
  finished cell, written as soon as it finishes (``write`` + ``flush`` + ``fsync``: a killed sweep
  loses at most the cells still running);
* ``{"type": "end", ...}`` when the session ends normally.

A cell's ``key`` is the hash of its plain-data description (:func:`pslam.experiments.spec.cell_key`),
so starting the same spec again skips every cell already recorded (``ok`` or ``error``: each cell
runs exactly once; ``retry_errors`` runs the failed ones again). A torn last line (the process died
mid-write) is cut off on resume, with a warning. The record holds everything to re-run a cell alone
(``pslam sweep SPEC --only KEY``): the cell, its seed, the code version.

Why JSON lines and not Parquet: a sweep must survive being killed at any moment, and a line
appended and fsynced is durable on its own, while a Parquet file is valid only once its footer is
written (so every cell would need a file of its own, or the file a rewrite per cell); the metrics
are nested dicts of differing shape per task, which JSON holds as they are; it needs no extra
dependency (pyarrow is not installed with pslam); and ``jq`` or ``pandas.read_json(path,
lines=True)`` read it directly (from there ``to_parquet`` when a study gets large enough for a
columnar file to pay off). At the end, ``table.md`` and ``plot.png`` are made from the file
(:mod:`pslam.experiments.report`), never from results held in memory, so the driver's memory does
not grow with the number of cells.
"""
from __future__ import annotations

import json
import os
import subprocess
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

from pslam.experiments.engine import Executor, Outcome, SerialExecutor, current_rss_mb
from pslam.experiments.spec import Cell, SweepSpec
from pslam.experiments.tasks import run_task_cell
from pslam.io.json_out import to_json

RESULTS = "results.jsonl"


def code_version() -> str:
    """``pslam.__version__``, plus ``git describe --always --dirty`` of the checkout when pslam
    runs from one (``0.1.0+g1a2b3c4-dirty``)."""
    import pslam

    version = pslam.__version__
    try:
        here = Path(pslam.__file__).resolve().parent.parent
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=here, capture_output=True, text=True,
                             timeout=5)
        if out.returncode == 0 and out.stdout.strip():
            version += "+g" + out.stdout.strip().removeprefix("g")
    except (OSError, subprocess.SubprocessError):
        pass
    return version


class ResultsFile:
    """The append-only JSON-lines file of a sweep (module docstring)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def records(self, repair: bool = False) -> list[dict]:
        """Every record in the file. A last line that is not complete JSON (a torn write) is
        skipped with a warning, and with ``repair`` cut off the file so appending goes on cleanly;
        any other bad line is skipped with a warning."""
        if not self.path.exists():
            return []
        data = self.path.read_bytes()
        cut = data.rfind(b"\n") + 1                 # everything before is whole lines
        out = []
        for i, line in enumerate(data[:cut].split(b"\n")[:-1]):
            if line.strip():
                try:
                    out.append(json.loads(line))
                except (json.JSONDecodeError, UnicodeDecodeError):
                    warnings.warn(f"{self.path}: bad line {i + 1} ignored ({len(line)} bytes)", stacklevel=2)
        tail = data[cut:]
        if tail.strip():
            try:
                out.append(json.loads(tail))
                cut = None                          # complete, only its newline is missing
            except (json.JSONDecodeError, UnicodeDecodeError):
                warnings.warn(f"{self.path}: torn last line ignored ({len(tail)} bytes: the sweep was killed while "
                              f"writing it; that cell runs again)", stacklevel=2)
        if repair and tail:
            with open(self.path, "r+b") as f:
                if cut is None:
                    f.seek(0, os.SEEK_END)
                    f.write(b"\n")
                else:
                    f.truncate(cut)
                f.flush()
                os.fsync(f.fileno())
        return out

    def append(self, record: dict) -> None:
        """Append one record as a line; on disk (fsync) before this returns."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = to_json(record, separators=(",", ":")) + "\n"
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())

    def latest(self) -> dict[str, dict]:
        """The last cell record of each key."""
        return {r["key"]: r for r in self.records() if r.get("type") == "cell"}


@dataclass
class SweepSummary:
    """What a sweep session did: cells in the grid, already done before, run now (``ran``),
    failed now (``errors``), left to run (``left``), and the driver's RSS (MiB) at start and end."""

    cells: int
    skipped: int
    ran: int
    errors: int
    left: int
    seconds: float
    rss_start_mb: float
    rss_end_mb: float
    out: Path


def _cell_record(spec: SweepSpec, cell: Cell, outcome: Outcome, version: str) -> dict:
    rec = {"type": "cell", "key": cell.key, "task": spec.task.name, "cell": cell.cell, "point": cell.point,
           "seed": cell.cell.get("seed"), "status": "ok" if outcome.ok else "error"}
    if outcome.ok:
        rec["result"] = outcome.value
    else:
        rec["error"], rec["traceback"] = outcome.error, outcome.traceback
    rec.update(seconds=round(outcome.seconds, 3), worker=outcome.worker, worker_rss_mb=outcome.worker_rss_mb,
               code_version=version, time=time.strftime("%Y-%m-%dT%H:%M:%S"))
    return rec


def run_sweep(spec: SweepSpec, executor: Executor | None = None, *, out: str | Path | None = None,
              only: list[str] | None = None, max_cells: int | None = None, retry_errors: bool = False,
              progress: bool = True, report: bool = True) -> SweepSummary:
    """Run the cells of ``spec`` not yet in ``OUT/results.jsonl`` on ``executor`` (default: serial)
    and write ``table.md`` / ``plot.png`` (``report``).

    ``out``: the folder (default: the spec's ``out``). ``only``: run just these keys (or key
    prefixes), done or not. ``max_cells``: stop after this many cells (the rest is left for a
    resume). A cell that raises is recorded with its error and the sweep goes on."""
    from tqdm import tqdm

    rss0 = current_rss_mb()
    t0 = time.perf_counter()
    folder = Path(out) if out is not None else spec.out
    if folder is None:
        raise ValueError("the spec names no out folder and none was given (--out)")
    executor = executor or SerialExecutor()
    results = ResultsFile(folder / RESULTS)
    if folder.is_dir() and any(folder.iterdir()) and not results.path.exists():
        raise ValueError(f"{folder}: not empty and not a sweep folder (no {RESULTS}); give another out folder")
    grid = spec.cells()
    if only:
        todo = [c for c in grid if any(c.key.startswith(k) for k in only)]
        missing = [k for k in only if not any(c.key.startswith(k) for c in grid)]
        if missing:
            raise ValueError(f"--only: no cell of this spec has key {', '.join(missing)}")
    else:
        done = {r["key"] for r in results.records(repair=True)
                if r.get("type") == "cell" and (r["status"] == "ok" or not retry_errors)}
        todo = [c for c in grid if c.key not in done]
    skipped = len(grid) - len(todo) if not only else 0
    left_over = todo[max_cells:] if max_cells is not None else []
    todo = todo[:max_cells] if max_cells is not None else todo
    version = code_version()
    results.append({"type": "start", "spec": spec.raw, "code_version": version, "executor": executor.name,
                    "cells": len(grid), "todo": len(todo), "time": time.strftime("%Y-%m-%dT%H:%M:%S")})
    errors = 0
    with tqdm(total=len(grid) if not only else len(todo), initial=skipped, desc=f"sweep {spec.task.name}",
              unit="cell", disable=not progress) as bar:
        for o in executor.imap_unordered(run_task_cell, [(spec.task.name, c.cell) for c in todo]):
            results.append(_cell_record(spec, todo[o.index], o, version))
            errors += not o.ok
            if not o.ok:
                bar.write(f"cell {todo[o.index].key} failed: {o.error}")
            bar.update(1)
    seconds = time.perf_counter() - t0
    results.append({"type": "end", "ran": len(todo), "errors": errors, "left": len(left_over),
                    "seconds": round(seconds, 1), "time": time.strftime("%Y-%m-%dT%H:%M:%S")})
    if report:
        from pslam.experiments.report import write_report
        write_report(spec, grid, results.latest(), folder)
    return SweepSummary(len(grid), skipped, len(todo), errors, len(left_over), seconds, rss0, current_rss_mb(),
                        folder)
