#!/usr/bin/env python3
"""Benchmark the loop-closing back end against the plain RBPF on every CARMEN log.

    python benchmarks/bench_loop_closure.py [--logs intel,infinite-corridor] [--seeds 0,1,2]
                                            [--backends rbpf,graph] [--particles 30]
                                            [--set refit_rounds=1 ...] [--rbpf KEY=VALUE ...]
                                            [--noise-seed 1]
                                            [--out out/bench_loop_closure]

For each ``*-noisy.log.gz`` in the data-set folder (:func:`pslam.io.datasets.datasets_dir`; with
``--noise-seed S``, its corrected log drifted anew by ``odometry_noise.py`` with seed S instead:
the same drift model, a realisation the back end was not tuned on; seed 0 is the shipped noisy
log), each backend (:func:`pslam.eval.runs.run_log` ``backend=``) and each seed: ATE without alignment, ATE
after the best rigid 2-D alignment (Umeyama, no scale), RPE translation / rotation over 1 m pairs
(:func:`pslam.eval.metrics.trajectory_scores`; the constant-timestamp logs are matched by order),
ms per scan (wall clock, and CPU time of this process and of the back end's worker process, which
runs beside the filter (:mod:`pslam.agent.slam.backend_worker`); the machine may be shared; the
revisit score below is computed after the timed run), wall seconds of
the run, for ``graph`` the closures accepted, and the revisit consistency (mean / 90th percentile,
mm; :class:`pslam.eval.consistency.LogRevisits`) of the run and of the reference, with all faces of
the walls mixed and with ``same_side`` (each wall face compared only with views from its side), which the
references cannot be scored against by ATE (docs/slam.md, "What the references can tell"). The map of
each run (occupancy probability, north up) is written to ``OUT/<log>-<backend>-s<seed>.png`` and
the table to ``OUT/results.json``. The numba kernels are compiled and loaded by a warm-up first (300
scans of the first log, both back ends' kernels, in this process so that the worker processes
forked later have them too). ``--set KEY=VALUE`` (``SECTION.KEY=VALUE`` for its closure, graph
and refinement sub-configs) overrides fields of the ``graph`` back end's
:class:`~pslam.agent.slam.graph_backend.BackendConfig`; ``--rbpf KEY=VALUE`` those of the filter's
:class:`~pslam.agent.slam.rbpf.RBPFConfig` (both back ends).
"""
from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from odometry_noise import write_noisy  # noqa: E402


def map_png(grid, path: Path) -> None:
    sub = grid.observed_bounds()
    p = grid.crop(grid.probability(), sub)
    cv2.imwrite(str(path), np.flipud((255 * (1.0 - p)).clip(0, 255).astype(np.uint8)))


def _cpu_s() -> float:
    """CPU seconds of this process and of its finished children (the back end's worker)."""
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


def run_case(log, ref, revisits, backend: str, seed: int, filter_cfg, config=None) -> tuple[dict, object]:
    """One run; ``revisits``: the log's :class:`~pslam.eval.consistency.LogRevisits` with all faces
    mixed and with ``same_side``."""
    from pslam.eval.metrics import trajectory_scores
    from pslam.eval.runs import run_log

    c0, t0 = _cpu_s(), time.perf_counter()
    r = run_log(log, filter_cfg, seed=seed, backend=backend,
                backend_config=config if backend == "graph" else None)
    cpu, wall = _cpu_s() - c0, time.perf_counter() - t0
    sc = trajectory_scores(r.timestamps, r.poses, ref.timestamps, ref.poses)
    row = {}
    for key, lr in zip(("revisit", "revisit_side"), revisits):
        est, rc = lr.score(r.timestamps, r.poses), lr.reference
        row |= {f"{key}_mean_mm": 1000 * est.mean_m, f"{key}_p90_mm": 1000 * est.p90_m,
                f"reference_{key}_mean_mm": 1000 * rc.mean_m, f"reference_{key}_p90_mm": 1000 * rc.p90_m}
    row |= {"backend": backend, "seed": seed, "scans": r.n_scans, "ate_m": sc.ate_m,
            "ate_aligned_m": sc.ate_aligned_m, "rpe_trans_m": sc.rpe_trans_m, "rpe_rot_deg": sc.rpe_rot_deg,
            "ms_per_scan": 1000.0 * wall / r.n_scans, "cpu_ms_per_scan": 1000.0 * cpu / r.n_scans,
            "wall_s": wall, "backend_stats": r.extra.get("backend")}
    return row, r.slam.best_map


def main(argv=None) -> int:
    from pslam.agent.slam.graph_backend import BackendConfig
    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.cli.common import script_config
    from pslam.eval.consistency import ConsistencyConfig, LogRevisits
    from pslam.eval.runs import run_log
    from pslam.io.carmen import read_carmen
    from pslam.io.datasets import datasets_dir
    from pslam.io.tum import read_tum

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", default=None, help="comma-separated log names (default: every *-noisy log)")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--backends", default="rbpf,graph")
    ap.add_argument("--particles", type=int, default=30)
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="BackendConfig overrides")
    ap.add_argument("--rbpf", nargs="*", default=[], metavar="KEY=VALUE", help="RBPFConfig overrides")
    ap.add_argument("--noise-seed", type=int, default=None,
                    help="drift each corrected log's odometry anew with this seed (odometry_noise.py) "
                         "instead of reading its *-noisy log")
    ap.add_argument("--out", default="out/bench_loop_closure")
    a = ap.parse_args(argv)
    if a.noise_seed is not None and a.noise_seed < 0:
        raise SystemExit(f"--noise-seed must be >= 0, got {a.noise_seed}")
    config = script_config(BackendConfig, a.set, "--set", "backend")
    filter_cfg = script_config(RBPFConfig, a.rbpf, "--rbpf", "rbpf", n_particles=a.particles)
    base = datasets_dir()
    if base is None:
        raise SystemExit("data sets not found (see pslam.io.datasets)")
    carmen = base / "carmen"
    names = a.logs.split(",") if a.logs else sorted(p.name[:-len("-noisy.log.gz")]
                                                     for p in carmen.glob("*-noisy.log.gz"))
    missing = [n for n in names if not (carmen / f"{n}-noisy.log.gz").is_file()]
    if missing:
        raise SystemExit(f"--logs: no {', '.join(f'{n}-noisy.log.gz' for n in missing)} in {carmen}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = [int(s) for s in a.seeds.split(",")]
    rows = []
    print("| log | backend | seed | ATE m | ATE aligned m | RPE trans m | RPE rot deg | ms/scan | "
          "CPU ms/scan | wall s | closures | revisit mean / p90 mm (reference) | same side (reference) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    warm = False
    tmp = tempfile.TemporaryDirectory()
    for name in names:
        path = carmen / f"{name}-noisy.log.gz"
        if a.noise_seed is not None:
            src = carmen / f"{name}-corrected.log.gz"
            if not src.is_file():
                raise SystemExit(f"--noise-seed: {src} not found (the corrected log is drifted anew)")
            path = write_noisy(src, Path(tmp.name) / path.name, a.noise_seed)
        log = read_carmen(path)
        ref = read_tum(carmen / f"{name}-ref.tum")
        revisits = (LogRevisits(log, ref), LogRevisits(log, ref, ConsistencyConfig(same_side=True)))
        if not warm:                                   # JIT warm-up of both back ends' kernels
            run_log(log, RBPFConfig(n_particles=2), max_scans=300, backend="graph",
                    backend_config=BackendConfig(background=False))
            warm = True
        for backend in a.backends.split(","):
            for seed in seeds:
                row, grid = run_case(log, ref, revisits, backend, seed, filter_cfg, config)
                row["log"], row["noise_seed"] = name, a.noise_seed
                rows.append(row)
                map_png(grid, out / f"{name}-{backend}-s{seed}.png")
                st = row["backend_stats"]
                print(f"| {name} | {backend} | {seed} | {row['ate_m']:.3f} | {row['ate_aligned_m']:.3f} | "
                      f"{row['rpe_trans_m']:.4f} | {row['rpe_rot_deg']:.3f} | {row['ms_per_scan']:.1f} | "
                      f"{row['cpu_ms_per_scan']:.1f} | {row['wall_s']:.1f} | "
                      f"{st['loop_edges'] if st else '-'} | {row['revisit_mean_mm']:.1f} / "
                      f"{row['revisit_p90_mm']:.1f} ({row['reference_revisit_mean_mm']:.1f} / "
                      f"{row['reference_revisit_p90_mm']:.1f}) | {row['revisit_side_mean_mm']:.1f} / "
                      f"{row['revisit_side_p90_mm']:.1f} ({row['reference_revisit_side_mean_mm']:.1f} / "
                      f"{row['reference_revisit_side_p90_mm']:.1f}) |", flush=True)
    tmp.cleanup()
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
