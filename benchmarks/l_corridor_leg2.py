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
the map) and the hypotheses made / retired (:func:`pslam.eval.second_leg.second_leg_at_corner`).
The issue's target: >= 50 % of leg 2's floor predicted, >= 90 % of it right. ``--png``: the map
at the corner for the last length (observed black / white, predicted floor light blue, predicted
wall dark blue).
"""
from __future__ import annotations

import argparse


def main(argv=None) -> int:
    from pslam.eval.prediction_runs import simulate_run
    from pslam.eval.second_leg import second_leg_at_corner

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
        r = second_leg_at_corner(run, L, args.png if i == len(lengths) - 1 else None)
        print(f"| {L:g} | {r['scan']} ({r['x_m']:.2f}) | {100 * r['predicted_share']:.1f} % of {r['floor_cells']} "
              f"| {100 * r['right_share']:.1f} % | {r['outside_cells']} | {r['hypotheses']} / {r['retired']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
