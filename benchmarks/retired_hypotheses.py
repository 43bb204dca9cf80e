"""How many retired hypotheses were right: the verification's false retirements.

A hypothesis retired by :meth:`~pslam.agent.prediction.hypothesis.HypothesisLayer.verify` should be
wrong. This script maps simulated runs with known poses (:func:`pslam.eval.prediction_runs.simulate_run`,
exact sensors), predicts every 10 scans (:func:`pslam.eval.hitrate.evaluate_run`) and scores every
hypothesis's cells against the world's occupancy raster (strict cells): a retired hypothesis that is
>= 85 % right was retired by mistake. Short-range lidars make the mistake common: a wall ahead seen
at a grazing angle is freed along its face before a beam hits it.

    python benchmarks/retired_hypotheses.py [--worlds l_corridor,office,gen:0-4] [--range 4 80]

Each run is made with the verification's ``grazing_guard`` off and on
(:class:`~pslam.agent.prediction.hypothesis.VerificationConfig`).
"""
from __future__ import annotations

import argparse

import numpy as np


def hypothesis_rightness(res) -> list[tuple[str, float]]:
    """``(status, fraction of cells right)`` of every hypothesis of an :class:`EvalResult`."""
    gt = np.asarray(res.gt_occ, bool)
    out = []
    for h in res.predictor.layer.hypotheses:
        right = (h.states == 1) == gt[h.rows, h.cols]
        out.append((h.status, float(right.mean()) if len(right) else float("nan")))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worlds", default="l_corridor,office,gen:0-4")
    ap.add_argument("--range", type=float, nargs="+", default=[4.0, 80.0], help="lidar max ranges (m)")
    args = ap.parse_args(argv)
    from dataclasses import replace

    from pslam.agent.prediction.hypothesis import VerificationConfig
    from pslam.eval.hitrate import EvalConfig, evaluate_run
    from pslam.eval.prediction_runs import simulate_run
    from pslam.eval.sources import expand_sources
    from pslam.sim.world.office_generator import generate_office

    print("| world | lidar range (m) | grazing guard | hypotheses | confirmed | retired | retired >= 85 % right | "
          "predicted m² | occ prec |")
    print("|---|---|---|---|---|---|---|---|---|")
    for src in expand_sources(args.worlds):
        world = generate_office(int(src[4:])) if src.startswith("gen:") else src
        for rmax in args.range:
            run = simulate_run(world, lidar={"range_max": rmax})
            for guard in (False, True):
                base = EvalConfig()
                config = replace(base, predictor=replace(base.predictor, verification=VerificationConfig(
                    grazing_guard=guard)))
                _row(src, rmax, guard, evaluate_run(run, config))
    return 0


def _row(src, rmax, guard, res) -> None:
    hs = hypothesis_rightness(res)
    ret = [f for s, f in hs if s == "retired"]
    m = res.metrics
    occ = m["hit"]["strict"]["occupied"]["precision"]
    print(f"| {src} | {rmax:g} | {'on' if guard else 'off'} | {len(hs)} | {sum(s == 'confirmed' for s, _ in hs)} | "
          f"{len(ret)} | {sum(f >= 0.85 for f in ret)} | {m['area']['predicted_m2']:.1f} | {100 * occ:.1f} |",
          flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
