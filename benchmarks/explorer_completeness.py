"""Do the explorers finish? Both frontier explorers on generated offices, RBPF with 30 particles.

    python benchmarks/explorer_completeness.py [--seeds 50 51 52] [--particles 30]

Per generator seed N (the office ``generate_office(N)``, episode seed N): final combined / correct
coverage, travel to 85 % correct coverage and total travel of the nearest-frontier and the
prediction-aware explorer, coverage_goal 1.0 (run until no goal is left), 4000 steps at most.
Seeds 50–52 are the report of the "explorers that stop short" issue (0.75 / 0.87 / 0.93 combined
coverage for prediction-aware before the fix); they were never used for tuning.
"""
from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym

import pslam  # noqa: F401  (registers the environments)
from pslam.eval.episodes import run_exploration
from pslam.sim.world.office_generator import generate_office


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[50, 51, 52])
    ap.add_argument("--particles", type=int, default=30)
    ap.add_argument("--max-steps", type=int, default=4000)
    args = ap.parse_args()
    for n in args.seeds:
        for explorer in ("frontier", "prediction-aware"):
            env = gym.make("PSlam/Office-Explore-v0", world=generate_office(n),
                           config={"particles": args.particles, "coverage_goal": 1.0},
                           max_episode_steps=args.max_steps)
            t = time.perf_counter()
            m = run_exploration(env, explorer, seed=n, max_steps=args.max_steps).metrics()
            env.close()
            keep = ("steps", "travel_m", "final_coverage", "final_coverage_correct", "travel_to_85_correct_m")
            print(json.dumps({"office": n, "explorer": explorer, **{k: m[k] for k in keep},
                              "wall_s": round(time.perf_counter() - t, 1)}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
