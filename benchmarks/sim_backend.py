#!/usr/bin/env python3
"""The SLAM back ends against ground truth in the simulator, over a fixed set of runs.

    python benchmarks/sim_backend.py [--runs office@0-4,gen:5-10@0] [--backends graph,rbpf]
                                     [--set lag_nodes=40 refinement.n_eff=2 ...] [--workers 2]
                                     [--out out/sim-backend.json]

Each run (``WORLD@SEEDS``: a world name or ``gen:N`` generator seed, ``gen:A-B`` for several, and
the simulator seeds) drives the world's scripted route with 30 particles
(:func:`pslam.eval.runs.run_sim`; the back end's configuration is
:func:`pslam.eval.runs.sim_backend_config` with the ``--set`` overrides of
:class:`~pslam.agent.slam.graph_backend.BackendConfig` fields, ``SECTION.KEY`` for its
sub-configs) and prints the ATE (m) and the RPE over 1 m of travel (translation mm, rotation deg)
against the true trajectory, with the wall time.

The default runs are the eleven the back end's simulator figures in docs/slam.md use, split as
there: office seeds 0-2 and gen:5-7 are the runs changes were chosen on, office seeds 3-4 and
gen:8-10 were held out (their means are printed apart). Runs go to ``--workers`` processes, one
run each.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

TUNED = {("office", 0), ("office", 1), ("office", 2), ("gen:5", 0), ("gen:6", 0), ("gen:7", 0)}


def parse_runs(text: str) -> list[tuple[str, int]]:
    """``"office@0-4,gen:5-10@0"`` -> ``[("office", 0), ..., ("gen:10", 0)]``."""
    def ints(s: str) -> list[int]:
        a, _, b = s.partition("-")
        return list(range(int(a), int(b or a) + 1))

    out = []
    for item in text.split(","):
        world, sep, seeds = item.strip().rpartition("@")
        if not sep or not world:
            raise SystemExit(f"--runs {item!r}: expected WORLD@SEEDS, e.g. office@0-2 or gen:5-7@0")
        worlds = [f"gen:{n}" for n in ints(world[4:])] if world.startswith("gen:") else [world]
        out += [(w, s) for w in worlds for s in ints(seeds)]
    return out


def parse_sets(items: list[str]) -> dict:
    """``["lag_nodes=40", "refinement.n_eff=2"]`` -> ``{"lag_nodes": 40, "refinement": {"n_eff":
    2.0}}``, checked against :class:`BackendConfig` (``SECTION.KEY``: a scalar of one of its
    sub-configs: closure, graph, refinement)."""
    from pslam.agent.slam.graph_backend import BackendConfig
    from pslam.cli.common import script_overrides

    return script_overrides(BackendConfig, items, "--set", "backend")


def backend_config(sets: dict):
    """:func:`pslam.eval.runs.sim_backend_config` with the overrides of :func:`parse_sets`."""
    from dataclasses import replace

    from pslam.eval.runs import sim_backend_config

    cfg = sim_backend_config()
    flat = {k: v for k, v in sets.items() if not isinstance(v, dict)}
    subs = {k: replace(getattr(cfg, k), **v) for k, v in sets.items() if isinstance(v, dict)}
    return replace(cfg, **flat, **subs)


def filter_config(items: list[str]):
    """The filter's :class:`~pslam.agent.slam.rbpf.RBPFConfig` with the ``--rbpf`` overrides (the
    simulator's sensor model still replaces its odometry model and gating, :func:`run_sim`)."""
    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.cli.common import script_config

    return script_config(RBPFConfig, items, "--rbpf", "rbpf")


def run_one(job: tuple) -> dict:
    world, seed, backend, sets, rbpf = job
    from pslam.eval.metrics import ate, rpe
    from pslam.eval.runs import run_sim
    from pslam.eval.sources import world_of

    t0 = time.perf_counter()
    cfg = backend_config(sets) if backend == "graph" else None
    r = run_sim(world_of(world), filter_config(rbpf), seed=seed, backend=backend, backend_config=cfg)
    tr, rot, _ = rpe(r.poses, r.truth, 1.0)
    return {"world": world, "seed": seed, "backend": backend, "ate_m": round(float(ate(r.poses, r.truth)), 4),
            "rpe_mm": round(1000 * float(tr), 2), "rpe_deg": round(float(rot), 3),
            "wall_s": round(time.perf_counter() - t0, 1), "held_out": (world, seed) not in TUNED}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default="office@0-4,gen:5-10@0")
    ap.add_argument("--backends", default="graph")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="BackendConfig overrides")
    ap.add_argument("--rbpf", nargs="*", default=[], metavar="KEY=VALUE", help="RBPFConfig overrides")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="also write the rows as JSON here")
    args = ap.parse_args(argv)
    runs = parse_runs(args.runs)
    sets = parse_sets(args.set)
    filter_config(args.rbpf)                               # a bad --rbpf item fails here, once
    backends = [b.strip() for b in args.backends.split(",")]
    jobs = [(w, s, b, sets, args.rbpf) for b in backends for w, s in runs]
    print(f"# {len(jobs)} runs, BackendConfig overrides {sets or 'none'}, RBPFConfig overrides "
          f"{' '.join(args.rbpf) or 'none'}", flush=True)
    print("| world | seed | backend | ATE m | RPE mm | RPE deg | wall s | split |")
    print("|---|---|---|---|---|---|---|---|", flush=True)
    rows = []
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as ex:
        for row in ex.map(run_one, jobs):
            rows.append(row)
            print(f"| {row['world']} | {row['seed']} | {row['backend']} | {row['ate_m']:.4f} | {row['rpe_mm']:.1f} | "
                  f"{row['rpe_deg']:.3f} | {row['wall_s']:.0f} | {'held out' if row['held_out'] else 'tuned'} |",
                  flush=True)
    for b in backends:
        for name, pick in (("all", lambda r: True), ("tuned", lambda r: not r["held_out"]),
                           ("held out", lambda r: r["held_out"])):
            sel = [r for r in rows if r["backend"] == b and pick(r)]
            if sel:
                n = len(sel)
                print(f"{b}, {name} ({n} runs): mean ATE {sum(r['ate_m'] for r in sel) / n:.4f} m, "
                      f"RPE {sum(r['rpe_mm'] for r in sel) / n:.2f} mm / {sum(r['rpe_deg'] for r in sel) / n:.3f} deg")
    if args.out:
        from pslam.io.atomic import write_text_atomic
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(Path(args.out), json.dumps({"overrides": sets, "rbpf": args.rbpf, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
