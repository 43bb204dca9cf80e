"""Benchmark of the lidar ray caster: numba grid caster vs a pymunk ``segment_query_first`` per beam.

Run: ``python benchmarks/bench_lidar.py [--poses 200] [--beams 360]``

Maps: the office world (``worlds/office.yaml`` if present, else a synthetic 30 m × 20 m office with
~150 wall pieces generated here), a ~10,000-piece building (the office tiled 2 × 3 with its walls
cut into ~0.25 m pieces, like an imported occupancy map) and 10,000 random segments over
100 m × 100 m. For each map, 360-beam (360°) scans are cast from random free poses (≥ 0.3 m from
every wall). Reported per scan (µs, best of ``--repeat`` runs): ``RayCaster.cast``, the full
``Lidar.scan`` (noise, dropouts, colours), the pymunk baseline, the speed ratio, and the largest
distance difference between the two casters.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the pymunk baseline lives with the tests

from pymunk_raycast import pymunk_reference_scan, pymunk_space_from_segments  # noqa: E402

from pslam.core.geometry import Pose2D, point_segment_distance  # noqa: E402
from pslam.sim.lidar import Lidar, LidarConfig, RayCaster  # noqa: E402

W, H = 30.0, 20.0


def rect(x0, y0, x1, y1):
    return [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]


def synthetic_office(rng):
    """A 30 m × 20 m floor: a corridor (y 9–11) with six 5 m rooms on each side, doors, furniture."""
    segs = rect(0, 0, W, H)
    boxes = []
    for y in (9.0, 11.0):  # corridor walls with a 1 m door per room
        x = 0.0
        for k in range(6):
            door = 5.0 * k + 2.0
            segs.append([x, y, door, y])
            x = door + 1.0
        segs.append([x, y, W, y])
    for k in range(1, 6):  # room dividers
        segs.append([5.0 * k, 0, 5.0 * k, 9])
        segs.append([5.0 * k, 11, 5.0 * k, H])
    for k in range(6):  # two desks and a cabinet per room
        for y0 in (0.0, 11.0):
            for (w, h) in ((1.6, 0.8), (1.2, 0.6), (0.5, 0.5)):
                x = 5.0 * k + rng.uniform(0.4, 4.6 - w)
                y = y0 + rng.uniform(0.4, 8.6 - h)
                boxes.append((x, y, x + w, y + h))
    for x in (6.0, 14.0, 22.0):  # pillars in the corridor
        boxes.append((x, 9.8, x + 0.4, 10.2))
    for b in boxes:
        segs += rect(*b)
    return np.array(segs, float), boxes


def office_map(rng):
    try:
        from pslam.sim.world.loading import WORLDS_DIR, load_world
        if (WORLDS_DIR / "office.yaml").is_file():
            w = load_world("office")
            return "office (worlds/office.yaml)", w.segments(), w.segment_colors(), w.bounds
    except Exception as e:  # fall back to the synthetic floor
        print(f"# could not load worlds/office.yaml ({e}); using the synthetic office")
    segs, _ = synthetic_office(rng)
    return "office (synthetic 30x20 m)", segs, None, (0.0, 0.0, W, H)


def split(segs, piece):
    out = []
    for x1, y1, x2, y2 in segs:
        n = max(1, int(math.ceil(math.hypot(x2 - x1, y2 - y1) / piece)))
        s = np.linspace(0, 1, n + 1)
        xs, ys = x1 + s * (x2 - x1), y1 + s * (y2 - y1)
        out.append(np.stack([xs[:-1], ys[:-1], xs[1:], ys[1:]], 1))
    return np.vstack(out)


def building_map(office_segs, bounds, target=10_000):
    xmin, ymin, xmax, ymax = bounds
    tiles = [office_segs + [dx, dy, dx, dy] for dx in (0, xmax - xmin) for dy in (0, ymax - ymin, 2 * (ymax - ymin))]
    segs = np.vstack(tiles)
    total = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]).sum()
    pieces = split(segs, total / target)
    return pieces, (xmin, ymin, xmin + 2 * (xmax - xmin), ymin + 3 * (ymax - ymin))


def random_map(rng, n=10_000, size=100.0):
    p = rng.uniform(0, size, (n - 4, 2))
    a = rng.uniform(-np.pi, np.pi, n - 4)
    L = rng.uniform(0.3, 3.0, n - 4)
    segs = np.hstack([p, p + L[:, None] * np.stack([np.cos(a), np.sin(a)], 1)])
    return np.vstack([segs, rect(-1, -1, size + 1, size + 1)]), (0.0, 0.0, size, size)


def free_poses(rng, segs, bounds, n, clearance=0.3):
    xmin, ymin, xmax, ymax = bounds
    out = []
    while len(out) < n:
        cand = rng.uniform([xmin, ymin], [xmax, ymax], (4 * n, 2))
        d = np.min(np.concatenate([point_segment_distance(cand[i:i + 256], segs[:, :2], segs[:, 2:])
                                   for i in range(0, len(cand), 256)]), axis=1)
        out += cand[d >= clearance].tolist()
    th = rng.uniform(-np.pi, np.pi, n)
    return [Pose2D(x, y, t) for (x, y), t in zip(out[:n], th)]


def best_time(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench(name, segs, colors, bounds, args, rng):
    RayCaster(segs[:2])  # load the compiled kernels first, so that "build" times only the grid
    t0 = time.perf_counter()
    rc = RayCaster(segs, colors, cell_size=args.cell_size)
    build_ms = (time.perf_counter() - t0) * 1e3
    config = LidarConfig(num_beams=args.beams, fov_deg=360.0)
    lidar = Lidar(config, rc)
    beam = config.angles()
    poses = free_poses(rng, segs, bounds, args.poses)
    angs = [p.theta + beam for p in poses]
    org = [np.array([p.x, p.y]) for p in poses]
    rc.cast(org[0], angs[0], config.range_max)  # compiled already (cache); warm anyway
    scan_rng = np.random.default_rng(0)

    def run_cast():
        for o, a in zip(org, angs):
            rc.cast(o, a, config.range_max)

    def run_scan():
        for p in poses:
            lidar.scan(p, scan_rng)

    t_cast = best_time(run_cast, args.repeat) / len(poses) * 1e6
    t_scan = best_time(run_scan, args.repeat) / len(poses) * 1e6
    space = pymunk_space_from_segments(segs)
    npm = min(len(poses), args.pymunk_poses)
    res = []

    def run_pm():
        res.clear()
        for o, a in zip(org[:npm], angs[:npm]):
            res.append(pymunk_reference_scan(space, o, a, config.range_max))

    t_pm = best_time(run_pm, 1) / npm * 1e6
    maxdiff, mism = 0.0, 0
    for (pd, _), o, a in zip(res, org, angs):
        d, _ = rc.cast(o, a, config.range_max)
        both = np.isfinite(d) & np.isfinite(pd)
        mism += int(np.sum(np.isfinite(d) != np.isfinite(pd)))
        if both.any():
            maxdiff = max(maxdiff, float(np.abs(d[both] - pd[both]).max()))
    return dict(name=name, S=len(segs), h=rc.cell_size, cells=rc.grid_shape[0] * rc.grid_shape[1],
                build=build_ms, cast=t_cast, scan=t_scan, pm=t_pm, ratio=t_pm / t_cast, diff=maxdiff, mism=mism)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=200, help="random free poses per map")
    ap.add_argument("--pymunk-poses", type=int, default=100, help="poses for the (slow) pymunk baseline")
    ap.add_argument("--beams", type=int, default=360)
    ap.add_argument("--repeat", type=int, default=5, help="best of this many runs for the numba timings")
    ap.add_argument("--cell-size", type=float, default=None, help="grid cell (m); default automatic")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)

    name, segs, colors, bounds = office_map(rng)
    bsegs, bbounds = building_map(segs, bounds)
    rsegs, rbounds = random_map(rng)
    rows = [bench(name, segs, colors, bounds, args, rng),
            bench("building (office 2x3, ~0.25 m pieces)", bsegs, None, bbounds, args, rng),
            bench("random soup 100x100 m", rsegs, None, rbounds, args, rng)]
    import numba
    import pymunk
    print(f"# {args.beams}-beam 360° scans, range_max 80 m, {args.poses} random free poses per map "
          f"(pymunk: {args.pymunk_poses}); numba {numba.__version__}, pymunk {pymunk.version}, single thread")
    hdr = (f"{'map':40s} {'segments':>8s} {'cell m':>6s} {'cells':>7s} {'build ms':>8s} {'cast us':>8s} "
           f"{'scan us':>8s} {'pymunk us':>9s} {'speedup':>8s} {'max|dd| m':>9s} {'hit≠':>4s}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['name']:40s} {r['S']:8d} {r['h']:6.2f} {r['cells']:7d} {r['build']:8.1f} {r['cast']:8.1f} "
              f"{r['scan']:8.1f} {r['pm']:9.1f} {r['ratio']:7.0f}x {r['diff']:9.1e} {r['mism']:4d}")
    print("cast = RayCaster.cast (numba); scan = Lidar.scan incl. noise/dropout/colours; "
          "speedup = pymunk / cast; hit≠ = beams where exactly one caster reports a hit")


if __name__ == "__main__":
    main()
