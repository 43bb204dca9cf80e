#!/usr/bin/env python3
"""Which trajectory do the laser data prefer where the robot came back: the reference, or ours?

    python benchmarks/revisit_consistency.py [--logs edmonton,belgioioso] [--seed 0] [--particles 30]
                                             [--estimate LOG=PATH.tum ...] [--chunks MM]
                                             [--same-side] [--out out/revisit_consistency.json]

The ``*-ref.tum`` references are GMapping's corrections of the same scans, not ground truth, so an
aligned ATE against them holds both trajectories' errors. For each ``*-noisy`` log this scores, on
the same scans and the same revisit pairs (:class:`pslam.eval.consistency.LogRevisits`:
point-to-line distance of each endpoint to the endpoints seen >= 15 m of travel earlier; mean,
median and 90th percentile in mm, lower is better), these trajectories:

* ``reference`` — the ``*-ref.tum`` poses;
* ``graph`` — ``run_log(backend="graph")`` at ``--seed`` (or the TUM file given by ``--estimate``);
* ``dead reckoning`` — the noisy odometry (what the score gives for a wrong trajectory);
* what the score can see: the reference with seeded white heading noise of 0.05 / 0.1 deg added to
  each scan-to-scan increment (a random walk), and with every increment 0.5 % longer (the noise
  tool's distance over-count).

Each row also gives its aligned ATE against the reference (m). The table goes to stdout and, with
every figure, to ``--out`` (JSON, written atomically). Data sets: :func:`pslam.io.datasets.datasets_dir`.
``--same-side``: each wall face is compared only with views from its side
(:class:`pslam.eval.consistency.ConsistencyConfig` ``same_side``; docs/slam.md, "Revisit
consistency, each face from its side").

``--chunks MM`` also lists *where* the estimate lines up worse than the reference: every 10 m
stretch of travel (:meth:`pslam.eval.consistency.LogRevisits.chunks`) whose mean is more than MM mm
above the reference's there, with its scan numbers and the reference's position (how the infinite
corridor's seed-2 shortfall was found, docs/slam.md); printed only, not in the JSON.
"""
from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np


def perturbed(ref: np.ndarray, heading_sd_deg: float = 0.0, scale: float = 1.0, seed: int = 0) -> np.ndarray:
    """The reference rebuilt from its own increments, each heading increment plus white noise of
    ``heading_sd_deg`` and each translation times ``scale`` (first pose kept)."""
    from pslam.core.geometry import compose, relative_pose

    z = relative_pose(ref[:-1], ref[1:])
    z[:, :2] *= scale
    z[:, 2] += np.radians(heading_sd_deg) * np.random.default_rng(seed).standard_normal(len(z))
    out = np.empty_like(ref)
    out[0] = ref[0]
    for k in range(len(z)):
        out[k + 1] = compose(out[k], z[k])
    return out


def main(argv=None) -> int:
    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.eval.consistency import ConsistencyConfig, LogRevisits
    from pslam.eval.metrics import trajectory_scores
    from pslam.eval.runs import run_log
    from pslam.io.atomic import write_text_atomic
    from pslam.io.carmen import read_carmen
    from pslam.io.datasets import datasets_dir
    from pslam.io.tum import read_tum

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", default=None, help="comma-separated log names (default: every *-noisy log)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--particles", type=int, default=30)
    ap.add_argument("--estimate", action="append", default=[], metavar="LOG=PATH",
                    help="score this TUM trajectory as the log's estimate instead of running SLAM")
    ap.add_argument("--chunks", type=float, default=None, metavar="MM",
                    help="list the stretches where the estimate's mean is more than MM mm above the reference's")
    ap.add_argument("--same-side", action="store_true",
                    help="compare each wall face only with views from its side (ConsistencyConfig.same_side)")
    ap.add_argument("--out", default="out/revisit_consistency.json")
    a = ap.parse_args(argv)
    base = datasets_dir()
    if base is None:
        raise SystemExit("data sets not found (see pslam.io.datasets)")
    carmen = base / "carmen"
    given = dict(e.split("=", 1) for e in a.estimate)
    names = a.logs.split(",") if a.logs else sorted(p.name[:-len("-noisy.log.gz")]
                                                     for p in carmen.glob("*-noisy.log.gz"))
    rows = []
    print("| log | trajectory | aligned ATE vs reference m | mean mm | median mm | p90 mm | endpoints |")
    print("|---|---|---|---|---|---|---|")
    for name in names:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            log = read_carmen(carmen / f"{name}-noisy.log.gz")
        ref = read_tum(carmen / f"{name}-ref.tum")
        if name in given:
            t = read_tum(given[name])
            label, t_est, est = "estimate", t.timestamps, t.poses
        else:
            t0 = time.perf_counter()
            r = run_log(log, RBPFConfig(n_particles=a.particles), seed=a.seed, backend="graph")
            label, t_est, est = f"graph s{a.seed} ({time.perf_counter() - t0:.0f} s)", r.timestamps, r.poses
        lr = LogRevisits(log, ref, ConsistencyConfig(same_side=a.same_side))
        R, t_ref = lr.ref_poses, lr.timestamps
        cases = {label: (t_est, est), "dead reckoning": (t_ref, np.array([log.scans[i].pose for i in lr.scan_index])),
                 "reference + 0.05 deg/scan heading noise": (t_ref, perturbed(R, 0.05)),
                 "reference + 0.1 deg/scan heading noise": (t_ref, perturbed(R, 0.1)),
                 "reference, translations x 1.005": (t_ref, perturbed(R, scale=1.005))}
        scores = {"reference": lr.reference, **{what: lr.score(*case, what) for what, case in cases.items()}}
        if a.chunks is not None:
            for first, last, (x, y), e, rc in lr.chunks(t_est, est, label):
                if e.points and 1000 * (e.mean_m - rc.mean_m) > a.chunks:
                    print(f"  {name} scans {first}-{last} at ({x:.1f}, {y:.1f}) m: mean / p90 "
                          f"{1000 * e.mean_m:.1f} / {1000 * e.p90_m:.1f} mm, reference {1000 * rc.mean_m:.1f} / "
                          f"{1000 * rc.p90_m:.1f} ({e.points} endpoints)", flush=True)
        cases["reference"] = (t_ref, R)
        for what, c in scores.items():
            ate = trajectory_scores(*cases[what], ref.timestamps, ref.poses).ate_aligned_m
            row = {"log": name, "trajectory": what, "same_side": a.same_side, "ate_aligned_m": ate,
                   "mean_mm": 1000 * c.mean_m, "median_mm": 1000 * c.median_m, "p90_mm": 1000 * c.p90_m,
                   "points": c.points, "share": c.share}
            rows.append(row)
            print(f"| {name} | {what} | {row['ate_aligned_m']:.3f} | {row['mean_mm']:.1f} | "
                  f"{row['median_mm']:.1f} | {row['p90_mm']:.1f} | {c.points} |", flush=True)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, json.dumps(rows, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
