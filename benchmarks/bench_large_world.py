"""Large worlds: reset and step time and peak memory of the exploration env as the world grows.

The world is the office (31 m × 20 m) placed in the south-west corner of an empty square hall of
side ``--side`` metres (its outer wall drawn as one closed polyline), so the robot sees the same
scene whatever the hall's size: a step that costs more in a larger hall scales with the map, not
with what the robot sees. Prints, for each side, the reset time (s), the mean step time (ms) over
``--steps`` seeded random actions, and the process's peak resident memory (MB, ``ru_maxrss``,
monotone: run one side per process for exact peaks).

    python benchmarks/bench_large_world.py --sides 50,1000 [--steps 20] [--env PSlam/Office-Explore-v0]
"""
from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import pslam  # noqa: F401  (registers the environments)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the hall world lives with the tests
from synthetic import hall_world  # noqa: E402


def measure(env_id: str, side: float, steps: int, particles: int) -> dict:
    """Reset time (s), mean step time (ms) and peak RSS (MB) of ``env_id`` on ``hall_world(side)``."""
    kwargs = {"config": {"particles": particles}} if "Explore" in env_id else {}
    t0 = time.perf_counter()
    env = gym.make(env_id, world=hall_world(side), **kwargs)
    env.reset(seed=0)
    reset_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, 2)).astype(np.float32)
    actions[:, 0] = np.abs(actions[:, 0])
    t1 = time.perf_counter()
    for a in actions:
        env.step(a)
    step_ms = 1e3 * (time.perf_counter() - t1) / steps
    env.close()
    return {"side_m": side, "reset_s": reset_s, "step_ms": step_ms,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sides", default="50,1000", help="hall sides in metres, comma separated")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--particles", type=int, default=30)
    p.add_argument("--env", default="PSlam/Office-Explore-v0")
    a = p.parse_args(argv)
    measure(a.env, 40.0, 2, a.particles)  # compile the numba kernels outside the timings
    print(f"{a.env}, {a.particles} particles, {a.steps} steps")
    print(f"{'side (m)':>9} {'reset (s)':>10} {'step (ms)':>10} {'peak RSS (MB)':>14}")
    for side in (float(s) for s in a.sides.split(",")):
        r = measure(a.env, side, a.steps, a.particles)
        print(f"{r['side_m']:9.0f} {r['reset_s']:10.2f} {r['step_ms']:10.1f} {r['peak_rss_mb']:14.0f}")


if __name__ == "__main__":
    main()
