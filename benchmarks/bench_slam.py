#!/usr/bin/env python3
"""Benchmark the RBPF SLAM agent on the CARMEN logs: accuracy, speed and memory.

    python benchmarks/bench_slam.py [--logs intel,freiburg-079] [--particles 10,30,100] [--seed 0]
                                    [--grow] [--out out/bench_slam.json]

Each (log, particles) case runs in its own process so that its peak resident memory
(``resource.getrusage(...).ru_maxrss``) is its own. Reported per case: ATE / RPE (translation m,
rotation deg) of the final best particle's trajectory against ``*-ref.tum``, ms per scan of the
filter alone (log parsing and JIT compilation excluded: the kernels are compiled by a 3-scan warm-up
first), real-time factor (log duration / processing time), peak RSS of the process, the RSS of the
same process before the filter started (Python + numpy + numba + compiled kernels + the parsed
log), and the peak map data (tiles of all particles, copy-on-write shared) next to what N full
float32 copies of the grid would take.

By default the grid has fixed 60 m x 60 m bounds at 0.05 m (centred on the log's odometry), the
setting of the memory target; ``--grow`` lets it grow instead. Data sets are read from
``<repo>/../shared/datasets/carmen``.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "datasets" / "carmen"


def run_one(log_name: str, particles: int, seed: int, grow: bool, side: float = 60.0) -> dict:

    from pslam.agent.slam.occupancy_grid import GridConfig
    from pslam.agent.slam.rbpf import RBPF, RBPFConfig
    from pslam.core.resources import resident_memory_mb
    from pslam.eval.metrics import trajectory_scores
    from pslam.eval.runs import run_log
    from pslam.io.carmen import read_carmen
    from pslam.io.tum import read_tum

    log = read_carmen(DATA / f"{log_name}-noisy.log.gz")
    ref = read_tum(DATA / f"{log_name}-ref.tum")
    run_log(log, RBPFConfig(n_particles=2), seed=seed, max_scans=3)      # JIT warm-up
    odo = log.scan_odometry()
    cx, cy = (odo[:, 0].min() + odo[:, 0].max()) / 2, (odo[:, 1].min() + odo[:, 1].max()) / 2
    bounds = None if grow else (cx - side / 2, cy - side / 2, cx + side / 2, cy + side / 2)
    config = RBPFConfig(n_particles=particles, grid=GridConfig(bounds=bounds))
    base_rss = resident_memory_mb()
    slam = RBPF(config, seed=seed)
    t0 = time.perf_counter()
    for s in log.scans:
        slam.process(s.pose, s.ranges, s.angles, s.max_range, s.timestamp)
    dt = time.perf_counter() - t0
    ts, poses = slam.trajectory()
    sc = trajectory_scores(ts, poses, ref.timestamps, ref.poses)
    dr = trajectory_scores(log.scan_timestamps(), odo, ref.timestamps, ref.poses)
    span = float(ts.max() - ts.min())
    spec = slam.store.spec
    full = particles * spec.width * spec.height * 4
    return {
        "log": f"{log_name}-noisy", "particles": particles, "seed": seed, "scans": len(log.scans),
        "beams": len(log.scans[0].ranges),
        "ate_m": sc.ate_m, "rpe_trans_m": sc.rpe_trans_m, "rpe_rot_deg": sc.rpe_rot_deg,
        "dead_reckoning": {"ate_m": dr.ate_m, "rpe_trans_m": dr.rpe_trans_m, "rpe_rot_deg": dr.rpe_rot_deg},
        "ms_per_scan": 1000.0 * dt / len(log.scans), "seconds": dt, "real_time_factor": span / dt,
        "timing_ms_per_scan": {k: 1000.0 * v / len(log.scans) for k, v in slam.timing.items()},
        "resamples": slam.n_resamples,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "rss_before_filter_mb": base_rss,
        "peak_map_mb": slam.peak_map_bytes() / 1e6, "final_map_mb": slam.memory_bytes() / 1e6,
        "full_float32_copies_mb": full / 1e6,
        "grid": {"width": spec.width, "height": spec.height, "resolution": spec.resolution,
                 "fixed_bounds": bounds is not None},
        "cpu": os.cpu_count(),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", default="intel,freiburg-079")
    ap.add_argument("--particles", default="10,30,100")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--grow", action="store_true", help="growing grid instead of fixed 60 m bounds")
    ap.add_argument("--out", default=str(ROOT / "out" / "bench_slam.json"))
    ap.add_argument("--one", nargs=2, metavar=("LOG", "N"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one:
        print(json.dumps(run_one(a.one[0], int(a.one[1]), a.seed, a.grow)))
        return 0
    if not DATA.is_dir():
        print(f"data sets not found at {DATA}", file=sys.stderr)
        return 1
    rows = []
    for log_name in a.logs.split(","):
        for n in (int(v) for v in a.particles.split(",")):
            cmd = [sys.executable, __file__, "--one", log_name, str(n), "--seed", str(a.seed)]
            if a.grow:
                cmd.append("--grow")
            p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
            if p.returncode != 0:
                print(p.stderr, file=sys.stderr)
                return p.returncode
            r = json.loads(p.stdout.strip().splitlines()[-1])
            rows.append(r)
            print(f"{r['log']:20s} N={n:3d}  ATE {r['ate_m']:.3f} m  RPE {r['rpe_trans_m']:.4f} m "
                  f"{r['rpe_rot_deg']:.3f} deg  {r['ms_per_scan']:6.2f} ms/scan  RTF {r['real_time_factor']:6.1f}  "
                  f"peak RSS {r['peak_rss_mb']:.0f} MB (before filter {r['rss_before_filter_mb']:.0f})  "
                  f"map {r['peak_map_mb']:.0f} MB vs {r['full_float32_copies_mb']:.0f} MB full copies",
                  flush=True)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))
    print()
    print("| log | particles | ATE m | RPE trans m | RPE rot deg | ms/scan | real-time factor | "
          "peak RSS MB (before filter) | peak map MB (N full float32 copies) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['log']} | {r['particles']} | {r['ate_m']:.3f} | {r['rpe_trans_m']:.4f} | "
              f"{r['rpe_rot_deg']:.3f} | {r['ms_per_scan']:.2f} | {r['real_time_factor']:.1f} | "
              f"{r['peak_rss_mb']:.0f} ({r['rss_before_filter_mb']:.0f}) | "
              f"{r['peak_map_mb']:.0f} ({r['full_float32_copies_mb']:.0f}) |")
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
