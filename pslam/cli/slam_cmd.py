"""``pslam slam``: RBPF SLAM (with the loop-closing back end by default) on a CARMEN log or on a simulated run.

    pslam slam LOG_OR_WORLD --particles N --out DIR [--ref REF.tum] [--seed S] [--max-scans K]

``LOG_OR_WORLD`` is a CARMEN log (plain or gzip; a data-set name such as ``intel`` stands for the
data set's drifted log ``intel-noisy.log.gz``, scored against ``intel-ref.tum`` unless ``--ref``
names another), or a world (built-in name such as ``office``, a
world YAML/JSON, or ``gen:N``, the generated office of generator seed N), in which case the robot
drives one of the world's scripted routes in the simulator and SLAM is scored against the true
pose and the world's occupancy raster.

Writes to ``DIR``: ``trajectory.tum`` (the SLAM estimate: the optimised pose graph with the default
back end, the final best particle's whole path with ``--backend rbpf``), ``trajectory_online.tum``
(the estimate as it was at each scan), ``odometry.tum`` (dead
reckoning), ``map.png`` (occupancy probability, white = free, black = occupied, grey = unknown),
``trajectory.png`` (map with the estimate in red, the reference in green), ``map.yaml`` + ``map.pgm``
(ROS ``map_server`` trinary map), ``texture.png`` where the lidar gives colour (simulator), and
``metrics.json`` when there is a reference (``--ref``, or the simulator's true pose). On a log
``metrics.json`` also holds the revisit consistency of the estimate and of the reference
(``revisit_consistency``, :mod:`pslam.eval.consistency`), which needs no ground truth.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pslam.cli.common import add_overwrite_option, output_folder
from pslam.eval.sources import is_log
from pslam.io.json_out import to_json


def register(sub) -> None:
    p = sub.add_parser("slam", help="RBPF SLAM on a CARMEN log or a simulated run",
                       description="RBPF occupancy-grid SLAM (GMapping-style improved proposal) with a "
                                   "loop-closing pose-graph back end (--backend graph, the default) on a "
                                   "CARMEN laser log or on a simulated drive through a world.")
    p.add_argument("source", metavar="LOG_OR_WORLD",
                   help="CARMEN log (.log / .log.gz; a data-set name such as intel = its drifted "
                        "log, scored against its reference) or a world (built-in name, YAML/JSON file, "
                        "gen:N = the generated office of generator seed N)")
    p.add_argument("--particles", type=int, default=30, help="number of particles (default: 30)")
    p.add_argument("--out", default="out/slam", help="output folder (default: out/slam)")
    add_overwrite_option(p)
    p.add_argument("--ref", default=None, help="reference trajectory (TUM) to score a log against")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--max-scans", type=int, default=None, metavar="K",
                   help="process only the first K scans (log) or control steps (simulator)")
    p.add_argument("--resolution", type=float, default=0.05, help="map resolution in m (default: 0.05)")
    p.add_argument("--route", default=None, help="simulator: route to drive (default: tour, or the first)")
    p.add_argument("--backend", choices=("rbpf", "graph"), default="graph",
                   help="'graph' (default) = the filter plus a loop-closing pose-graph back end "
                        "(docs/slam.md); 'rbpf' = the filter's final best particle alone, about half "
                        "the time. Measured (30 particles): simulated office ATE 0.010 / 0.022 / 0.009 m "
                        "with graph against 0.054 / 0.043 / 0.058 (seeds 0-2), generated offices 11-30 "
                        "mean 0.019 against 0.044; on the logs over seeds 0-2 aligned ATE intel "
                        "0.049 against 0.056 m, freiburg-079 0.070 against 0.070, edmonton 0.15 against "
                        "0.14, belgioioso 0.15 against 0.17, and the infinite corridor, which only graph "
                        "closes, 0.32 / 0.62 / 1.00 against 6.0 / 1.1 / 1.3 m")
    p.add_argument("--drop-no-return", action="store_true",
                   help="log: ignore max-range ('no return') readings instead of clearing free space "
                        "with them (cleaner maps outside windows, less accurate on freiburg-079)")
    p.set_defaults(handler=run_slam)


def run_slam(args) -> int:
    from dataclasses import replace

    from tqdm import tqdm

    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.cli.common import CommandError
    from pslam.eval.slam_report import write_slam_outputs

    if args.particles < 1:
        raise CommandError(f"--particles must be >= 1, got {args.particles}")
    if args.max_scans is not None and args.max_scans < 1:
        raise CommandError(f"--max-scans must be >= 1, got {args.max_scans}")
    if not args.resolution > 0:
        raise CommandError(f"--resolution must be > 0, got {args.resolution}")
    config = RBPFConfig(n_particles=args.particles)
    config = replace(config, grid=replace(config.grid, resolution=float(args.resolution)))
    if args.ref and not is_log(args.source):
        raise CommandError("--ref is for logs; a simulated run is scored against the true pose")
    _dataset_source(args)
    with output_folder(args, "slam") as run:          # --out checked before the run
        result = (_run_log if is_log(args.source) else _run_world)(args, config, tqdm)
        write_slam_outputs(run.staging, result)
        m = result.get("metrics")
        if m:
            print(to_json(m.get("summary", m)))
    return 0


# --------------------------------------------------------------------------- sources

def _dataset_source(args) -> None:
    """A bare data-set name (``intel``, ``edmonton``, ...; not a file here) stands for the data set's
    drifted log ``NAME-noisy.log.gz``, scored against its ``NAME-ref.tum`` unless ``--ref`` names
    another; says so on stderr. ``args`` is updated in place."""
    import sys

    from pslam.io.datasets import dataset_log

    name = str(args.source)
    if Path(name).exists():
        return
    noisy = dataset_log(name, "noisy")       # FileNotFoundError for one of the five not found
    if noisy is None:
        return
    ref = noisy.with_name(f"{name}-ref.tum")
    if args.ref is None and ref.is_file():
        args.ref = str(ref)
    args.source = str(noisy)
    print(f"pslam slam: {name}: the data set's drifted log {noisy}"
          + (f", scored against {args.ref}" if args.ref else ""), file=sys.stderr)


def _run_log(args, config, tqdm) -> dict:
    from pslam.eval.runs import check_log_memory, run_log
    from pslam.eval.slam_report import log_run_metrics, require_matching_reference
    from pslam.io.carmen import read_carmen
    from pslam.io.tum import read_tum

    ref = read_tum(args.ref) if args.ref else None       # fail early on a bad reference
    log = read_carmen(args.source, max_scans=args.max_scans)
    if ref is not None:
        require_matching_reference(log.scan_timestamps(), ref.timestamps, args.source, f"--ref {args.ref}")
    check_log_memory(log.scans, config)                  # refuse an oversized run before its progress bar
    bar = tqdm(total=len(log.scans), desc=f"slam {Path(args.source).name}", unit="scan")
    try:
        r = run_log(log, config, seed=args.seed, progress=bar.update, drop_no_return=args.drop_no_return,
                    backend=args.backend)
    finally:
        bar.close()
    info, metrics = log_run_metrics(r, ref, args.source, args.seed, log)
    if metrics is None:
        print(to_json(info))
    return {"slam": r.slam, "timestamps": r.timestamps, "poses": r.poses, "online": r.online_poses,
            "odometry": r.odometry, "ref": ref, "colors": False, "metrics": metrics}


def _run_world(args, config, tqdm) -> dict:
    from pslam.eval.runs import run_sim
    from pslam.eval.slam_report import sim_run_metrics
    from pslam.eval.sources import world_of
    from pslam.io.tum import Trajectory

    bar = []                      # created on the first step, so a bad world gives no empty bar

    def progress(k):
        if not bar:
            bar.append(tqdm(desc=f"slam {args.source}", unit="step"))
        bar[0].update(k)

    try:
        r = run_sim(world_of(args.source), config, seed=args.seed, max_steps=args.max_scans, route=args.route,
                    progress=progress, backend=args.backend)
    finally:
        if bar:
            bar[0].close()
    t = np.arange(r.n_scans) * r.extra["control_period"]
    metrics = sim_run_metrics(r, args.seed)
    if "backend" in r.extra:
        metrics["backend"] = r.extra["backend"]          # closures, searches, timing (metrics.json)
    return {"slam": r.slam, "timestamps": r.timestamps, "poses": r.poses, "online": r.online_poses,
            "odometry": r.odometry, "ref": Trajectory(t, r.truth), "colors": True,
            "metrics": metrics}
