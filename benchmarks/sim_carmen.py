#!/usr/bin/env python3
"""Simulated CARMEN data sets with an exact reference: buildings the real logs do not cover.

    python benchmarks/sim_carmen.py [--worlds ring:0-2,office,gen:5] [--spacing 0.5]
                                    [--noise-seed 0] [--out out/sim-carmen]
    PSLAM_DATASETS=out/sim-carmen python benchmarks/bench_loop_closure.py --logs ring-0,office

The five real logs' references are GMapping's corrections, not ground truth, and cover five
buildings. This drives the simulator along a world's scripted route (privileged true pose) with a
SICK LMS200 as the data sets' (180 readings at 1 deg, 80 m, 1 cm range noise) and writes, per
world, what the data sets hold (``../shared/datasets/README``), under ``--out``/carmen/:

* ``NAME-corrected.log.gz``: an ODOM message every control step (0.1 s) and a FLASER message
  every ``--spacing`` m of travel or 0.5 rad of turn, both with the true laser pose;
* ``NAME-noisy.log.gz``: the same with the data sets' odometry drift
  (:func:`odometry_noise.write_noisy`, seed ``--noise-seed``);
* ``NAME-ref.tum``: the true laser pose of every scan (exact, unlike the real logs').

Worlds: ``ring:S`` (``ring:A-B`` for several) is :func:`ring_world` of seed S, a building of
nested loops (a ring of corridors around a courtyard, cut by a cross corridor, as the issue's
"square of corridors with a cross corridor"), driven round the ring and then round both of its
halves, and ``bigring:S`` one three times as long; ``office``, ``l_corridor`` and ``gen:N`` (the
office generator's seed N) drive their tour.
FLASER's fixed geometry (first reading at -90 deg, pi / n apart) is met by 180 beams over 179 deg
and a laser frame turned 0.5 deg to the left of the robot's heading.
"""
from __future__ import annotations

import argparse
import gzip
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from odometry_noise import write_noisy  # noqa: E402

BEAMS, FOV_DEG, RANGE_MAX = 180, 179.0, 80.0
LASER_YAW = math.radians(0.5)          # beam i of the simulator at (-89.5 + i) deg = FLASER's (-90 + i) deg


def ring_world(seed: int, big: bool = False):
    """A building of nested loops (seeded): corridors 2 m wide (wall centre lines) round a
    rectangle of 34-48 m x 24-34 m (``big``: 100-140 m x 30-50 m, a loop of 260-380 m as the
    infinite corridor's), a cross corridor through its middle, and 1 m wide door recesses 0.3-0.6 m
    deep every 3-6 m along every corridor wall. Routes: ``tour``: round the ring, then the cross
    corridor and round each half (about 2.4 x the ring's length)."""
    from pslam.sim.world.builtin import CORRIDOR_COLOR, DOOR_COLOR
    from pslam.sim.world.layout import Plan, snap
    from pslam.sim.world.tours import check_routes
    from pslam.sim.world.world import Pose2D, World

    rng = np.random.default_rng(seed)
    W, H = (rng.uniform(100, 140), rng.uniform(30, 50)) if big else (rng.uniform(34, 48), rng.uniform(24, 34))
    W, H, c = snap(W), snap(H), 2.0
    ym = snap(H / 2 - 1 + rng.uniform(-3, 3))
    plan = Plan(0.05)
    h = plan.h
    corridors = {"south": (0, 0, W, c), "north": (0, H - c, W, H), "west": (0, c, c, H - c),
                 "east": (W - c, c, W, H - c), "cross": (c, ym, W - c, ym + c)}
    for name, rect in corridors.items():
        plan.space(name, rect, CORRIDOR_COLOR, "corridor")
    for x0, x1 in ((0, c), (W - c, W)):
        plan.opening((x0 + h, c), (x1 - h, c))
        plan.opening((x0 + h, H - c), (x1 - h, H - c))
    for x in (c, W - c):
        plan.opening((x, ym + h), (x, ym + c - h))

    def recesses(lo, hi):
        """Centres along [lo, hi] 3-6 m apart, the first 1.5-4 m in, none within 1.5 m of ``hi``."""
        out, u = [], lo + rng.uniform(1.5, 4.0)
        while u < hi - 1.5:
            out.append(u)
            u += rng.uniform(3.0, 6.0)
        return out

    k = 0

    def recesses_in(wall, sign, lo, hi, horizontal: bool):
        """Recesses 0.3-0.6 m deep into the wall at ``wall`` (its y if ``horizontal``, else its x),
        on the side ``sign`` (+1 / -1), along [lo, hi]."""
        nonlocal k
        for u in recesses(lo, hi):
            d = rng.uniform(0.3, 0.6)
            a, b = sorted((wall, wall + sign * d))
            rect, p, q = (u - 0.5, a, u + 0.5, b), (u - 0.5 + h, wall), (u + 0.5 - h, wall)
            if not horizontal:                                         # the same with x and y swapped
                rect, p, q = (rect[1], rect[0], rect[3], rect[2]), p[::-1], q[::-1]
            plan.space(f"recess{k}", rect, DOOR_COLOR, "recess")
            plan.opening(p, q)
            k += 1

    recesses_in(0, -1, c, W - c, True)                                 # outer walls: south, north,
    recesses_in(H, 1, c, W - c, True)
    recesses_in(0, -1, c, H - c, False)                                # west, east
    recesses_in(W, 1, c, H - c, False)
    for y_wall, sign in ((c, 1), (ym, -1), (ym + c, 1), (H - c, -1)):  # courtyard walls
        recesses_in(y_wall, sign, c, W - c, True)
    for x_wall, sign in ((c, 1), (W - c, -1)):
        for lo, hi in ((c, ym), (ym + c, H - c)):
            recesses_in(x_wall, sign, lo, hi, False)
    walls, _, ext = plan.build()
    start = Pose2D(1.0, 1.0, 0.0)
    bounds = (ext[0] - 1.0, ext[1] - 1.0, ext[2] + 1.0, ext[3] + 1.0)
    world = World(f"{'bigring' if big else 'ring'}-{seed}", bounds, walls, {"start": start},
                  "a ring of corridors round a courtyard, cut by a cross corridor")
    e, n, m = W - 1.0, H - 1.0, ym + 1.0
    world.routes = {"tour": np.array([[1, 1], [e, 1], [e, n], [1, n], [1, 1],          # the ring
                                      [1, m], [e, m], [e, n], [1, n], [1, m],          # the north half
                                      [e, m], [e, 1], [1, 1]], float)}                 # the south half
    check_routes(world.validate())
    return world


def make_world(spec: str):
    from pslam.sim.world.builtin import BUILTIN
    from pslam.sim.world.office_generator import generate_office

    if spec.startswith(("ring:", "bigring:")):
        kind, _, seed = spec.partition(":")
        return ring_world(int(seed), big=kind == "bigring")
    if spec.startswith("gen:"):
        w = generate_office(int(spec[4:]))
        w.name = f"gen-{spec[4:]}"
        return w
    if spec in BUILTIN:
        return BUILTIN[spec]()
    raise SystemExit(f"--worlds: {spec!r} is not ring:S, bigring:S, gen:N or one of {', '.join(BUILTIN)}")


def drive(world, spacing: float, seed: int = 0, max_steps: int = 40000):
    """``(odom, scans)`` of a drive along the world's tour: every control step ``(t, laser pose)``,
    and ``(t, laser pose, ranges)`` every ``spacing`` m of travel or 0.5 rad of turn (the first and
    last steps included). Laser pose: world frame, m / rad."""
    from pslam.eval.routes import choose_route, drive_route, route_follower
    from pslam.sim.slam_env import PSlamEnv

    env = PSlamEnv(world, config={"lidar": {"num_beams": BEAMS, "fov_deg": FOV_DEG, "range_max": RANGE_MAX}})
    obs, info = env.reset(seed=seed)
    _, waypoints = choose_route(env.world, None)
    follower = route_follower(env, waypoints)
    odom, scans = [], []
    last = None

    def record(k, obs, info):
        nonlocal last
        x, y, th = (float(v) for v in info["pose"])
        pose = (x, y, math.atan2(math.sin(th + LASER_YAW), math.cos(th + LASER_YAW)))
        t = k * env.control_period
        odom.append((t, pose))
        if last is None or math.hypot(x - last[0], y - last[1]) >= spacing \
                or abs(math.remainder(th - last[2], 2 * math.pi)) >= 0.5:
            scans.append((t, pose, np.asarray(obs["lidar_ranges"], np.float64).copy()))
            last = (x, y, th)

    record(0, obs, info)
    last_obs = obs
    for k, (step_obs, _, _, _, step_info) in enumerate(drive_route(env, follower, obs, info, max_steps), 1):
        record(k, step_obs, step_info)
        last_obs = step_obs
    if not follower.done:
        raise SystemExit(f"{world.name}: the route did not end in {max_steps} steps")
    if scans[-1][0] != odom[-1][0]:
        scans.append((odom[-1][0], odom[-1][1], np.asarray(last_obs["lidar_ranges"], np.float64).copy()))
    env.close()
    return odom, scans


def write_log(path: Path, odom, scans, range_max: float) -> Path:
    """A corrected CARMEN log: ODOM and FLASER messages in time order, every pose the true one."""
    lines = ["# simulated by benchmarks/sim_carmen.py: every pose is the true laser pose\n",
             f"PARAM robot_front_laser_max {range_max:g} nohost 0\n"]
    events = [(t, 0, p, None) for t, p in odom] + [(t, 1, p, r) for t, p, r in scans]
    for t, kind, (x, y, th), r in sorted(events, key=lambda e: (e[0], e[1])):
        pose = f"{x:.6f} {y:.6f} {th:.6f}"
        if kind == 0:
            lines.append(f"ODOM {pose} 0 0 0 {t:.6f} sim {t:.6f}\n")
        else:
            ranges = " ".join(f"{v:.3f}" for v in r)
            lines.append(f"FLASER {len(r)} {ranges} {pose} {pose} {t:.6f} sim {t:.6f}\n")
    tmp = path.with_name(path.name + ".part")
    with gzip.open(tmp, "wt") as f:
        f.writelines(lines)
    tmp.replace(path)
    return path


def parse_worlds(text: str) -> list[str]:
    """``"ring:0-2,office"`` -> ``["ring:0", "ring:1", "ring:2", "office"]``."""
    out = []
    for item in text.split(","):
        item = item.strip()
        kind, sep, rest = item.partition(":")
        if not sep:
            out.append(item)
            continue
        a, _, b = rest.partition("-")
        if not (a.isdigit() and (b or a).isdigit()):
            raise SystemExit(f"--worlds {item!r}: expected {kind}:N or {kind}:A-B with whole numbers")
        out += [f"{kind}:{n}" for n in range(int(a), int(b or a) + 1)]
    return out


def main(argv=None) -> int:
    from pslam.io.tum import write_tum

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worlds", default="ring:0-2,office")
    ap.add_argument("--spacing", type=float, default=0.5, help="m of travel between scans")
    ap.add_argument("--noise-seed", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0, help="the simulator's seed (lidar noise, dropouts)")
    ap.add_argument("--out", default="out/sim-carmen")
    a = ap.parse_args(argv)
    if not a.spacing > 0:
        raise SystemExit(f"--spacing must be > 0 m, got {a.spacing}")
    if a.noise_seed < 0:
        raise SystemExit(f"--noise-seed must be >= 0, got {a.noise_seed}")
    carmen = Path(a.out) / "carmen"
    carmen.mkdir(parents=True, exist_ok=True)
    for spec in parse_worlds(a.worlds):
        world = make_world(spec)
        odom, scans = drive(world, a.spacing, a.seed)
        name = world.name                 # the noisy log last: its presence means the set is whole
        write_tum(carmen / f"{name}-ref.tum", [t for t, _, _ in scans], np.array([p for _, p, _ in scans]))
        src = write_log(carmen / f"{name}-corrected.log.gz", odom, scans, RANGE_MAX)
        write_noisy(src, carmen / f"{name}-noisy.log.gz", a.noise_seed)
        travel = sum(math.hypot(q[1][0] - p[1][0], q[1][1] - p[1][1]) for p, q in zip(odom, odom[1:]))
        print(f"{name}: {len(scans)} scans, {travel:.0f} m, {odom[-1][0]:.0f} s -> {src.parent}/{name}-*",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
