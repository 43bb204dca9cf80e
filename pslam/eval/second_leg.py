"""The paper's L-corridor: how much of the second leg is predicted before the robot reaches the
corner (the issue's target: at least half of leg 2's floor, at least 90 % of it right). Used by
``benchmarks/l_corridor_leg2.py`` and the tests."""
from __future__ import annotations

import numpy as np


def second_leg_at_corner(run, length_m: float, png: str | None = None) -> dict:
    """Map ``run`` (a :func:`~pslam.eval.prediction_runs.simulate_run` of ``l_corridor``) with its
    true poses and predict every 10 scans as ``pslam eval hitrate`` does, with corridor
    continuation ``length_m`` (m; 0 = registration alone), up to the first scan past x = 18 m (the
    corner square). Returns, for leg 2's floor (the world's free cells of x in [18, 20] m, y in
    [2, 15] m): ``predicted_share`` (cells that held a prediction while unknown), ``right_share``
    (of the predictions inside leg 2), ``outside_cells`` (predicted elsewhere), the scan and the
    hypotheses made / retired. ``png``: write the map at that scan (observed black / white,
    unknown grey, predicted floor light blue, predicted wall dark blue)."""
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
            r = pred.step(tri, run.poses[k, :2], k)
            made += len(r.new)
            retired += len(r.retired)
            st = pred.layer.state         # the layer only changes in step(): once after each is enough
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
