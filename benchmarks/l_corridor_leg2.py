#!/usr/bin/env python3
"""The paper's L-corridor: how much of the second leg is predicted before the robot reaches the corner.

    python benchmarks/l_corridor_leg2.py [--lengths 0,6,8,10] [--png out/l_corridor_leg2.png]

Drives the built-in ``l_corridor`` (route A -> C, the simulator's default 80 m lidar, exact
sensors), maps with the true poses and runs the structure predictor every 10 scans exactly as
``pslam eval hitrate`` does (0.05 m map, 0.1 m prediction raster), for each corridor-continuation
length (``PredictorConfig.corridor.length_m``, :mod:`pslam.agent.prediction.corridor`; 0 = off,
registration alone). It stops at the first scan the robot is past x = 18 m (leg 2's west wall: the
corner square) and reports, for leg 2's floor (the true free cells of x in [18, 20] m, y in [2, 15] m):
the share predicted by then (cells that held a prediction before they were observed, or still do),
the share of those predictions that is right, the predicted cells outside leg 2 (anywhere else in
the map) and the hypotheses made / retired. The issue's target: >= 50 % of leg 2's floor predicted,
>= 90 % of it right. ``--png``: the map at the corner for the last length (observed black / white,
predicted floor light blue, predicted wall dark blue).
"""
from __future__ import annotations

import argparse

import numpy as np


def leg2_at_corner(run, length_m: float, png: str | None = None) -> dict:
    from pslam.agent.prediction.predictor import StructurePredictor
    from pslam.agent.slam.occupancy_grid import GridConfig, MapStore
    from pslam.core.tristate import downsample_tristate
    from pslam.eval.hitrate import hitrate_config

    cfg = hitrate_config(predictor={"corridor": {"length_m": length_m}})
    store = MapStore(GridConfig(resolution=cfg.map_resolution, bounds=run.bounds, usable_range=cfg.usable_range))
    grid = store.new_grid()
    _, spec = downsample_tristate(np.full((grid.spec.height, grid.spec.width), -1, np.int8), cfg.factor,
                                  grid.spec, cfg.offset)
    pred = StructurePredictor(spec, cfg.predictor)
    gt, _ = run.world.occupancy_raster(spec=spec)
    H, W = spec.shape
    yy, xx = np.mgrid[0:H, 0:W]
    X = spec.origin_x + (xx + 0.5) * spec.resolution
    Y = spec.origin_y + (yy + 0.5) * spec.resolution
    leg2 = (X > 18.0) & (X < 20.0) & (Y > 2.0) & (Y < 15.0)
    floor = leg2 & ~np.asarray(gt, bool)
    ever = np.full((H, W), -1, np.int8)          # the first prediction a cell had while unknown
    made = retired = 0
    tri = None
    for k in range(len(run)):
        grid.integrate_scan(run.poses[k], run.ranges[k], run.angles, run.max_range)
        if k % cfg.predict_every == 0:
            tri, _ = downsample_tristate(grid.tri_state(), cfg.factor, None, cfg.offset)
            st = pred.layer.state
            new = (ever < 0) & (st >= 0) & (tri < 0)
            ever[new] = st[new]
            r = pred.step(tri, run.poses[k, :2], k)
            made += len(r.new)
            retired += len(r.retired)
            st = pred.layer.state
            new = (ever < 0) & (st >= 0) & (tri < 0)
            ever[new] = st[new]
        if run.poses[k, 0] >= 18.0:
            break
    got = floor & (ever >= 0)
    inleg = leg2 & (ever >= 0)
    right = inleg & (ever == (~floor & leg2).astype(np.int8))
    if png:
        import cv2
        img = np.full((H, W, 3), 128, np.uint8)
        img[tri == 0] = 255
        img[tri == 1] = 0
        img[pred.layer.state == 0] = (255, 200, 120)
        img[pred.layer.state == 1] = (200, 0, 0)
        cv2.imwrite(png, cv2.resize(np.flipud(img), None, fx=3, fy=3, interpolation=cv2.INTER_NEAREST))
    return {"length_m": length_m, "scan": k, "x_m": float(run.poses[k, 0]), "floor_cells": int(floor.sum()),
            "predicted_share": float(got.sum() / floor.sum()),
            "right_share": float(right.sum() / inleg.sum()) if inleg.any() else float("nan"),
            "outside_cells": int(((ever >= 0) & ~leg2).sum()), "hypotheses": made, "retired": retired}


def main(argv=None) -> int:
    from pslam.eval.prediction_runs import simulate_run

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lengths", default="0,6,8,10", help="corridor continuation lengths (m), comma-separated")
    ap.add_argument("--png", default=None, help="write the map at the corner for the last length here")
    args = ap.parse_args(argv)
    lengths = [float(v) for v in args.lengths.split(",")]
    run = simulate_run("l_corridor")
    print("| corridor.length_m | scan (x m) | leg-2 floor predicted | of it right | predicted outside leg 2 (cells) "
          "| hypotheses / retired |")
    print("|---|---|---|---|---|---|")
    for i, L in enumerate(lengths):
        r = leg2_at_corner(run, L, args.png if i == len(lengths) - 1 else None)
        print(f"| {L:g} | {r['scan']} ({r['x_m']:.2f}) | {100 * r['predicted_share']:.1f} % of {r['floor_cells']} "
              f"| {100 * r['right_share']:.1f} % | {r['outside_cells']} | {r['hypotheses']} / {r['retired']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
