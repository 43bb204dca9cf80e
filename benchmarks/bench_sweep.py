"""Sweep engine: parallel speed-up with serial-identical numbers, and flat driver memory.

    python benchmarks/bench_sweep.py [--workers 2] [--ray local] [--max-steps 300] [--particles 10]
                                     [--cells 200] [--hitrate-steps 20] [--skip-speed]

1. **Speed** (both modes in one run): a 12-episode ``explore`` sweep (frontier and
   prediction-aware explorers × l_corridor, gen:0, gen:1 × seeds 0, 1) serially, then on
   ``--workers`` local processes (or Ray, ``--ray``). Reports both wall times, their ratio (target
   ≤ 0.6 with 2 workers on 2 cores), whether every number of every cell equals the serial run's
   (wall-clock fields ``seconds`` / ``timing`` left out), and the workers' peak RSS. Before it, a
   calibration: the same ratio for pure-CPU cells, i.e. what the cores give two processes at the
   moment (on a machine shared with other jobs, well above 0.5).
2. **Memory**: a ``hitrate`` sweep of ``--cells`` generated offices (``gen:0`` ...) with
   ``--hitrate-steps`` simulation steps each, on the same executor, with the driver's RSS at the
   start, the end and its peak while results stream in (target: flat, not growing with cells).

Each sweep writes its results folder under a temporary directory (the real engine path: JSON lines,
fsync per cell, table and plot at the end). The machine's load average is printed before each
part: other processes on the cores make the parallel ratio worse and say nothing about the engine.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from pslam.experiments.engine import current_rss_mb, make_executor
from pslam.experiments.spec import parse_spec
from pslam.experiments.sweep import RESULTS, ResultsFile, run_sweep

CLOCK = ("seconds", "timing")


def _load() -> str:
    try:
        return "load average " + " ".join(f"{v:.1f}" for v in os.getloadavg()) + f" on {os.cpu_count()} cores"
    except OSError:
        return "load average n/a"


def _numbers(folder: Path) -> dict:
    return {k: ({x: y for x, y in r["result"].items() if x not in CLOCK} if r["status"] == "ok" else r["error"])
            for k, r in ResultsFile(folder / RESULTS).latest().items()}


def spin(n: int) -> int:
    """A pure-CPU cell (no I/O, no memory traffic): what the cores give two processes right now."""
    acc = 0
    for i in range(n):
        acc = (acc * 31 + i) % 1000003
    return acc


def calibrate(args) -> None:
    """The same speed-up measured on :func:`spin` cells: the machine's share of parallelism, which
    bounds the sweep's (the gap between the two is the engine's overhead)."""
    cells = [3_000_000] * 12
    t0 = time.perf_counter()
    a = make_executor(1).map(spin, cells)
    serial = time.perf_counter() - t0
    with make_executor(args.workers, args.ray) as executor:
        executor.map(spin, cells[:2])                       # workers started and warm
        t0 = time.perf_counter()
        b = executor.map(spin, cells)
        parallel = time.perf_counter() - t0
    print(f"calibration, 12 pure-CPU cells: serial {serial:.1f} s, {executor.name} {parallel:.1f} s, ratio "
          f"{parallel / serial:.2f} (1 / workers = {1 / args.workers:.2f} on idle cores); same results: {a == b}")


def speed(args, root: Path) -> None:
    data = {"task": "explore", "axes": {"explorer": ["frontier", "prediction-aware"],
                                        "world": ["l_corridor", "gen:0", "gen:1"], "seed": [0, 1]},
            "set": {"particles": args.particles, "max_steps": args.max_steps}, "plot": {"x": "world"}}
    spec = parse_spec(data, "bench")
    print(f"# speed: {len(spec.cells())} explore episodes, {args.particles} particles, ≤ {args.max_steps} steps; "
          f"{_load()}")
    t0 = time.perf_counter()
    run_sweep(spec, make_executor(1), out=root / "serial", progress=False)
    serial = time.perf_counter() - t0
    print(f"serial            {serial:7.1f} s   ({_load()})", flush=True)
    t0 = time.perf_counter()
    with make_executor(args.workers, args.ray) as executor:
        run_sweep(spec, executor, out=root / "parallel", progress=False)
        name = executor.name
    parallel = time.perf_counter() - t0
    a, b = _numbers(root / "serial"), _numbers(root / "parallel")
    rss = [r["worker_rss_mb"] for r in ResultsFile(root / "parallel" / RESULTS).latest().values()]
    errors = sum(isinstance(v, str) for v in b.values())
    print(f"{name:17s} {parallel:7.1f} s   ratio {parallel / serial:.2f} (target ≤ 0.6)   ({_load()})")
    cs = [sum(r["seconds"] for r in ResultsFile(root / f / RESULTS).latest().values()) for f in ("serial", "parallel")]
    print(f"sum of the cells' own wall times: serial {cs[0]:.1f} s, parallel {cs[1]:.1f} s (more: the cores were "
          f"shared; ideal parallel wall ≈ {cs[1] / args.workers:.1f} s + start-up)")
    print(f"every number equals the serial run's: {a == b} ({len(a)} cells, {errors} failed)")
    print(f"worker peak RSS: max {max(rss):.0f} MiB, mean {sum(rss) / len(rss):.0f} MiB over {len(rss)} cells")


def memory(args, root: Path) -> None:
    data = {"task": "hitrate", "axes": {"world": f"gen:0-{args.cells - 1}"},
            "set": {"max_steps": args.hitrate_steps}}
    spec = parse_spec(data, "bench")
    print(f"# memory: {args.cells} hit-rate runs of generated offices, {args.hitrate_steps} steps each; {_load()}")
    peak = [current_rss_mb()]
    real_append = ResultsFile.append

    def sampled(self, record):                  # the driver's RSS as each result streams in
        real_append(self, record)
        peak.append(current_rss_mb())

    ResultsFile.append = sampled
    t0 = time.perf_counter()
    try:
        with make_executor(args.workers, args.ray) as executor:
            s = run_sweep(spec, executor, out=root / "memory", progress=False)
    finally:
        ResultsFile.append = real_append
    tenth = max(1, len(peak) // 10)
    print(f"{s.ran} cells ({s.errors} failed) in {time.perf_counter() - t0:.1f} s on {executor.name}")
    print(f"driver RSS: start {s.rss_start_mb:.0f} MiB, after the first {tenth} cells {peak[tenth]:.0f} MiB, "
          f"end {s.rss_end_mb:.0f} MiB, peak while streaming {max(peak):.0f} MiB; results file "
          f"{(root / 'memory' / RESULTS).stat().st_size / 1e3:.0f} kB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ray", default=None, help="run the parallel part on Ray (local, auto, HOST:PORT)")
    ap.add_argument("--particles", type=int, default=10)
    ap.add_argument("--max-steps", type=int, default=300, help="steps per explore episode (default: 300)")
    ap.add_argument("--cells", type=int, default=200, help="hit-rate cells of the memory part (0: skip it)")
    ap.add_argument("--hitrate-steps", type=int, default=20, help="simulation steps per hit-rate cell")
    ap.add_argument("--skip-speed", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        if not args.skip_speed:
            calibrate(args)
            speed(args, Path(tmp))
        if args.cells > 0:
            memory(args, Path(tmp))


if __name__ == "__main__":
    main()
