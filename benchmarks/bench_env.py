"""Environment speed: steps per second and peak memory of PSlam/Office-v0 with a 360-beam lidar.

Runs the same seeded action sequence twice in one process: with the numba ray caster (the env's
own lidar) and with a baseline lidar made of one pymunk ``segment_query_first`` per beam, and
prints both with their ratio. Also times the parts of a step.

    python benchmarks/bench_env.py [--steps 20000] [--world office]
"""
from __future__ import annotations

import argparse
import platform
import resource
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the pymunk baseline lives with the tests

from pymunk_raycast import pymunk_reference_scan, pymunk_space_from_segments  # noqa: E402

import pslam  # noqa: E402, F401  (registers the environments)
from pslam.sim.lidar import Lidar, LidarScan  # noqa: E402


class PymunkLidar(Lidar):
    """Baseline: the same scan semantics, ray casting by one pymunk query per beam."""

    def __init__(self, lidar: Lidar, segments, colors):
        super().__init__(lidar.config, lidar.raycaster)
        self.space = pymunk_space_from_segments(segments)
        self.colors_table = colors

    def scan(self, pose_world, rng=None):
        config = self.config
        n = config.num_beams
        normals = rng.standard_normal(n) if rng is not None else np.zeros(n)
        uniforms = rng.random(n) if rng is not None else np.ones(n)
        true, seg = pymunk_reference_scan(self.space, (pose_world.x, pose_world.y),
                                          pose_world.theta + self.angles, config.range_max)
        hit = np.isfinite(true)
        r = np.where(hit, np.clip(true + config.range_noise_std * normals, config.range_min, config.range_max),
                     config.range_max)
        r[uniforms < config.dropout_prob] = 0.0
        colors = np.zeros((n, 3), np.uint8)
        colors[hit] = self.colors_table[seg[hit]]
        return LidarScan(r.astype(np.float32), colors, true, self.angles, seg)


def run(env, actions, seed):
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    return len(actions) / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--world", default="office")
    args = ap.parse_args()
    env = gym.make("PSlam/Office-v0", world=args.world, config={"lidar": {"num_beams": 360, "fov_deg": 360.0}},
                   max_episode_steps=None).unwrapped
    rng = np.random.default_rng(0)
    # smooth random actions: the robot wanders, bumps into walls, turns
    actions = np.clip(np.cumsum(rng.normal(0, 0.15, (args.steps, 2)), axis=0) * 0.3, -1, 1).astype(np.float32)
    run(env, actions[:200], 0)                                # warm-up (numba compile/caches)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    sps = run(env, actions, 1)
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    # parts of a step, timed on the final state
    pose = env.robot.pose
    parts = {}
    n_rep = 3000
    t = time.perf_counter()
    for _ in range(n_rep):
        env.robot.drive(0.0, 0.0, env.control_period / env.substeps, env.substeps)
    parts[f"physics (pymunk, {env.substeps} substeps)"] = (time.perf_counter() - t) / n_rep
    t = time.perf_counter()
    for _ in range(n_rep):
        scan = env.lidar.scan(pose, env.np_random)
    parts["lidar scan (numba, 360 beams)"] = (time.perf_counter() - t) / n_rep
    t = time.perf_counter()
    for _ in range(n_rep):
        env.coverage.update(pose, scan.angles, scan.true_ranges, env.lidar_config.range_max)
    parts["reward footprint (OpenCV fill)"] = (time.perf_counter() - t) / n_rep

    segments, colors = env.world.segments(), env.world.segment_colors()
    env.lidar = PymunkLidar(env.lidar, segments, colors)
    n_base = max(1000, args.steps // 10)
    sps_base = run(env, actions[:n_base], 1)

    print(f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, one process")
    print(f"world: {env.world.name} ({len(segments)} wall pieces), lidar 360 beams / 360°, "
          f"control period {env.control_period} s, {env.substeps} substeps")
    print(f"{'lidar':28s} {'steps':>7s} {'steps/s':>9s} {'us/step':>8s}")
    print(f"{'numba ray caster (env)':28s} {args.steps:7d} {sps:9.0f} {1e6 / sps:8.1f}")
    print(f"{'pymunk query per beam':28s} {n_base:7d} {sps_base:9.0f} {1e6 / sps_base:8.1f}")
    print(f"ratio numba / pymunk-per-beam: {sps / sps_base:.1f}x")
    print(f"peak RSS: {rss1:.0f} MiB (before the timed run: {rss0:.0f} MiB)")
    print("parts of a step (us): " + ", ".join(f"{k} {v * 1e6:.1f}" for k, v in parts.items()))


if __name__ == "__main__":
    main()
