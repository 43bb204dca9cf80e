"""Soak: many steps with resets, resident memory at the start and at the end.

    python benchmarks/soak.py [--sim-steps 100000] [--explore-steps 10000] [--episode 500]

Runs ``PSlam/Office-v0`` (the simulator alone) for ``--sim-steps`` seeded random actions and
``PSlam/Office-Explore-v0`` (simulator + P-SLAM agent, 30 particles, predictor on) for
``--explore-steps``, each with a reset every ``--episode`` steps (new seed each time), and prints
the process's resident memory (``VmRSS``, MB) after the first reset, at every reset and at the end.
Memory that keeps growing from episode to episode is a leak; a constant level after the first
episodes is the caches of the map store, the lidar and numba.
"""
from __future__ import annotations

import argparse
import time

from pslam.core.resources import resident_memory_mb as rss_mb


def soak(env_id: str, steps: int, episode: int, seed: int = 0, **kwargs) -> dict:
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)

    env = gym.make(env_id, max_episode_steps=episode + 1, **kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    start = rss_mb()
    levels, resets, t0 = [start], 0, time.perf_counter()
    for k in range(1, steps + 1):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated or k % episode == 0:
            resets += 1
            env.reset(seed=seed + resets)
            levels.append(rss_mb())
    wall = time.perf_counter() - t0
    env.close()
    return {"env": env_id, "steps": steps, "resets": resets, "rss_start_mb": round(start, 1),
            "rss_end_mb": round(rss_mb(), 1), "rss_max_mb": round(max(levels), 1),
            "rss_by_episode_mb": [round(v, 1) for v in levels[:: max(1, len(levels) // 10)]],
            "steps_per_s": round(steps / wall, 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sim-steps", type=int, default=100_000)
    ap.add_argument("--explore-steps", type=int, default=10_000)
    ap.add_argument("--episode", type=int, default=500, help="steps between resets (default: 500)")
    args = ap.parse_args(argv)
    import json
    if args.sim_steps:
        print(json.dumps(soak("PSlam/Office-v0", args.sim_steps, args.episode)), flush=True)
    if args.explore_steps:
        print(json.dumps(soak("PSlam/Office-Explore-v0", args.explore_steps, args.episode)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
