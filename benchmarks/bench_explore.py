"""Exploration-env speed: steps per second of PSlam/Office-Explore-v0 (SLAM + prediction + reward
inside) and the share of each part of a step, with a frontier explorer choosing the actions (its
own planning time is reported apart: it is the policy, not the env).

    python benchmarks/bench_explore.py [--particles 30] [--steps 1000] [--env PSlam/Office-Explore-v0]

Runs on one core (numba threads are not used by pslam's kernels).
"""
from __future__ import annotations

import argparse
import functools
import time

import gymnasium as gym

import pslam  # noqa: F401  (registers the environments)
from pslam.agent.navigation.exploration import FrontierExplorer


def timed(obj, name, bucket, key):
    fn = getattr(obj, name)

    @functools.wraps(fn)
    def wrapper(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            bucket[key] = bucket.get(key, 0.0) + time.perf_counter() - t

    setattr(obj, name, wrapper)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="PSlam/Office-Explore-v0")
    ap.add_argument("--particles", type=int, nargs="+", default=[30])
    ap.add_argument("--steps", type=int, default=1000)
    args = ap.parse_args()
    print(f"# {args.env}, {args.steps} steps per run, frontier explorer, coverage goal off")
    print(f"{'particles':>9s} {'steps/s':>8s} {'ms/step':>8s}  shares of env.step: sim / SLAM / predictor / "
          f"map views+reward+obs   (explorer ms/step)")
    for n in args.particles:
        env = gym.make(args.env, config={"particles": n, "coverage_goal": 1.0}, max_episode_steps=None)
        base = env.unwrapped
        obs, info = env.reset(seed=0)
        t = {}
        timed(base.sim, "step", t, "sim")
        ex = FrontierExplorer()
        env_time = explorer_time = 0.0
        steps = 0
        for _ in range(args.steps):
            steps += 1
            t0 = time.perf_counter()
            observed, predicted, spec = base.agent.combined()
            action = ex(observed, spec, info["pose_estimate"])
            t1 = time.perf_counter()
            if ex.finished:
                break
            obs, r, term, trunc, info = env.step(action)
            t2 = time.perf_counter()
            explorer_time += t1 - t0
            env_time += t2 - t1
        slam = base.agent.timing["slam"]
        pred = base.agent.timing["predict"]
        sim = t["sim"]
        rest = env_time - sim - slam - pred
        print(f"{n:9d} {steps / env_time:8.1f} {1e3 * env_time / steps:8.2f}  "
              f"{sim / env_time:5.1%} / {slam / env_time:5.1%} / {pred / env_time:5.1%} / {rest / env_time:5.1%}"
              f"   ({1e3 * explorer_time / steps:.2f})")
        env.close()


if __name__ == "__main__":
    main()
