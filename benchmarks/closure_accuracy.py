#!/usr/bin/env python3
"""How far the loop closures are from the truth, in the simulator.

    python benchmarks/closure_accuracy.py [--world office] [--seeds 0,1,2] [--max-steps N]

For each seed, drives the world's route with the graph back end (:func:`pslam.eval.runs.run_sim`,
``backend="graph"``, 30 particles) and compares every loop edge with the true relative pose of
its two nodes' scans:

* ``edge``: the edges as the back end made them (submaps and queries from its own poses): mean
  translation error, mean |heading error|, and the median of ``e^T Omega e`` (the error as the pose
  graph measures it, in the measurement's frame, under the edge's information less the isotropic
  floor; the refinement's scale is calibrated so that this is about 2.37, the median of a
  chi-square with three degrees of freedom: :mod:`pslam.agent.slam.scan_refinement`);
* ``true-pose``: each closure's submap and query rebuilt from the *true* poses and matched again
  from the true pose, by the branch and bound alone and then refined: the matcher's own accuracy.

Prints one row per seed and measure, and the run's ATE.
"""
from __future__ import annotations

import argparse
import math

import numpy as np


def edge_errors(r):
    """Per loop edge: ``(|dxy| m, |dtheta| rad, chi2)`` of its measurement against the true poses,
    the error as the pose graph measures it (:meth:`PoseGraph._errors`)."""
    from pslam.agent.slam.pose_graph import LOOP, PoseGraph

    gb = r.slam.backend
    ii, jj, Z, Om, kind = gb.graph._arrays()
    loop = kind == LOOP
    c = gb.config
    floor = np.diag([c.loop_sd_xy ** -2, c.loop_sd_xy ** -2, c.loop_sd_theta ** -2])
    e, _, _ = PoseGraph._errors(r.truth[np.asarray(gb._key_scan)], ii[loop], jj[loop], Z[loop], False)
    chi2 = np.einsum("ei,eij,ej->e", e, Om[loop] - floor, e)
    return np.stack([np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 2]), chi2], 1)


def true_pose_errors(r):
    """Per loop edge: ``(lattice |dxy|, lattice |dtheta|, refined |dxy|, refined |dtheta|)`` with
    submap and query rebuilt from the true poses (refined NaN where the refinement refused)."""
    from pslam.agent.slam.loop_closure import build_submap, gather_surfels, match, transform, voxel_filter
    from pslam.agent.slam.pose_graph import LOOP
    from pslam.agent.slam.scan_refinement import refine
    from pslam.core.geometry import relative_pose, wrap_angle

    gb = r.slam.backend
    c, cc = gb.config, gb.config.closure
    ii, jj, _, _, kind = gb.graph._arrays()
    T = r.truth[np.asarray(gb._key_scan)]
    out = []
    for e in np.nonzero(kind == LOOP)[0]:
        i, j = int(ii[e]), int(jj[e])
        sm0 = next(s for s in gb.submaps if s.first <= i <= s.last)
        sm = build_submap(sm0.first, sm0.last, T, gb.points, cc, gb.surfels)
        first = gb.query_first(j)
        rel = relative_pose(T[j], T[first:j + 1])
        q = voxel_filter(np.concatenate([transform(rel[k - first], gb.points[k]) for k in range(first, j + 1)]),
                         c.query_voxel)
        qp, qn = gather_surfels(rel, gb.surfels[first:j + 1], cc.resolution)
        zt = relative_pose(T[sm0.first], T[j])
        m = match(sm, q, zt, 0.3, 0.05, cc)
        d = m.pose - zt
        rf = refine(sm.surfels, qp, qn, m.pose, c.refinement)
        dr = (rf.pose - zt) if rf.pose is not None else np.full(3, np.nan)
        out.append((math.hypot(d[0], d[1]), abs(wrap_angle(d[2])), math.hypot(dr[0], dr[1]),
                    abs(wrap_angle(dr[2])) if rf.pose is not None else np.nan))
    return np.array(out).reshape(-1, 4)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world", default="office", help="built-in world or gen:N (default: office)")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--max-steps", type=int, default=None)
    args = ap.parse_args(argv)
    from pslam.eval.runs import run_sim
    from pslam.eval.sources import world_of

    print(f"# {args.world}, graph back end, 30 particles")
    print("| seed | ATE m | edges | edge mean mm / mean deg / median chi2 | true-pose lattice mm / deg "
          "| true-pose refined mm / deg (refused) |")
    print("|---|---|---|---|---|---|")
    for seed in (int(s) for s in args.seeds.split(",")):
        r = run_sim(world_of(args.world), seed=seed, backend="graph", max_steps=args.max_steps, texture=False)
        ate = float(np.sqrt(np.mean(np.sum((r.poses[:, :2] - r.truth[:, :2]) ** 2, 1))))
        E, P = edge_errors(r), true_pose_errors(r)
        print(f"| {seed} | {ate:.4f} | {len(E)} | {1e3 * E[:, 0].mean():.1f} / {math.degrees(E[:, 1].mean()):.3f} / "
              f"{np.median(E[:, 2]):.2f} | {1e3 * P[:, 0].mean():.1f} / {math.degrees(P[:, 1].mean()):.3f} | "
              f"{1e3 * np.nanmean(P[:, 2]):.1f} / {math.degrees(np.nanmean(P[:, 3])):.3f} "
              f"({int(np.isnan(P[:, 2]).sum())}) |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
