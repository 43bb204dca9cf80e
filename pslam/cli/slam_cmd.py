"""``pslam slam``: RBPF SLAM on a CARMEN log or on a simulated run.

    pslam slam LOG_OR_WORLD --particles N --out DIR [--ref REF.tum] [--seed S] [--max-scans K]

``LOG_OR_WORLD`` is a CARMEN log (plain or gzip), or a world (built-in name such as ``office``, or a
world YAML/JSON), in which case the robot drives one of the world's scripted routes in the simulator
and SLAM is scored against the true pose and the world's occupancy raster.

Writes to ``DIR``: ``trajectory.tum`` (the final best particle's whole path, the SLAM estimate),
``trajectory_online.tum`` (the best particle's pose as it was at each scan), ``odometry.tum`` (dead
reckoning), ``map.png`` (occupancy probability, white = free, black = occupied, grey = unknown),
``trajectory.png`` (map with the estimate in red, the reference in green), ``map.yaml`` + ``map.pgm``
(ROS ``map_server`` trinary map), ``texture.png`` where the lidar gives colour (simulator), and
``metrics.json`` when there is a reference (``--ref``, or the simulator's true pose).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def register(sub) -> None:
    p = sub.add_parser("slam", help="RBPF SLAM on a CARMEN log or a simulated run",
                       description="RBPF occupancy-grid SLAM (GMapping-style improved proposal) on a "
                                   "CARMEN laser log or on a simulated drive through a world.")
    p.add_argument("source", metavar="LOG_OR_WORLD",
                   help="CARMEN log (.log / .log.gz) or a world (built-in name, YAML/JSON file)")
    p.add_argument("--particles", type=int, default=30, help="number of particles (default: 30)")
    p.add_argument("--out", default="out/slam", help="output folder (default: out/slam)")
    p.add_argument("--ref", default=None, help="reference trajectory (TUM) to score a log against")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--max-scans", type=int, default=None, metavar="K",
                   help="process only the first K scans (log) or control steps (simulator)")
    p.add_argument("--resolution", type=float, default=0.05, help="map resolution in m (default: 0.05)")
    p.add_argument("--route", default=None, help="simulator: route to drive (default: tour, or the first)")
    p.add_argument("--drop-no-return", action="store_true",
                   help="log: ignore max-range ('no return') readings instead of clearing free space "
                        "with them (cleaner maps outside windows, less accurate on freiburg-079)")
    p.set_defaults(handler=run_slam)


def _is_log(source: str) -> bool:
    p = Path(source)
    if not p.is_file():
        return False
    if p.suffix.lower() in (".yaml", ".yml", ".json"):
        return False
    return True


def run_slam(args) -> int:
    from dataclasses import replace

    from tqdm import tqdm

    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.cli.common import CommandError

    if args.particles < 1:
        raise CommandError(f"--particles must be >= 1, got {args.particles}")
    if args.max_scans is not None and args.max_scans < 1:
        raise CommandError(f"--max-scans must be >= 1, got {args.max_scans}")
    if not args.resolution > 0:
        raise CommandError(f"--resolution must be > 0, got {args.resolution}")
    cfg = RBPFConfig(n_particles=args.particles)
    cfg = replace(cfg, grid=replace(cfg.grid, resolution=float(args.resolution)))
    out = Path(args.out)
    if _is_log(args.source):
        result = _run_log(args, cfg, tqdm)
    else:
        if args.ref:
            raise CommandError("--ref is for logs; a simulated run is scored against the true pose")
        result = _run_world(args, cfg, tqdm)
    out.mkdir(parents=True, exist_ok=True)
    written = _write_outputs(out, result)
    m = result.get("metrics")
    if m:
        print(json.dumps(m.get("summary", m)))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


# --------------------------------------------------------------------------- sources

def _run_log(args, cfg, tqdm) -> dict:
    from pslam.eval.metrics import trajectory_scores
    from pslam.eval.runs import run_log
    from pslam.io.carmen import read_carmen
    from pslam.io.tum import read_tum

    ref = read_tum(args.ref) if args.ref else None       # fail early on a bad reference
    log = read_carmen(args.source, max_scans=args.max_scans)
    if ref is not None:
        from pslam.cli.score_cmd import require_matching_timestamps
        require_matching_timestamps(log.scan_timestamps(), ref.timestamps, args.source, f"--ref {args.ref}")
    bar = tqdm(total=len(log.scans), desc=f"slam {Path(args.source).name}", unit="scan")
    try:
        r = run_log(log, cfg, seed=args.seed, progress=bar.update, drop_no_return=args.drop_no_return)
    finally:
        bar.close()
    res = {"slam": r.slam, "timestamps": r.timestamps, "poses": r.poses, "online": r.online_poses,
           "odometry": r.odometry, "ref": ref, "colors": False}
    info = {"source": str(args.source), "scans": r.n_scans, "particles": cfg.n_particles,
            "seed": args.seed, "ms_per_scan": round(r.ms_per_scan, 3),
            "real_time_factor": _rtf(r.timestamps, r.seconds), "resamples": r.slam.n_resamples}
    if ref is not None:
        s = trajectory_scores(r.timestamps, r.poses, ref.timestamps, ref.poses)
        so = trajectory_scores(r.timestamps, r.online_poses, ref.timestamps, ref.poses)
        d = trajectory_scores(r.timestamps, r.odometry, ref.timestamps, ref.poses)
        res["metrics"] = {"run": info, "slam": s.as_dict(), "slam_online": so.as_dict(),
                          "dead_reckoning": d.as_dict(),
                          "summary": {"ate_m": round(s.ate_m, 4), "rpe_trans_m": round(s.rpe_trans_m, 4),
                                      "rpe_rot_deg": round(s.rpe_rot_deg, 3),
                                      "ms_per_scan": info["ms_per_scan"]}}
    else:
        res["metrics"] = None
        print(json.dumps(info))
    return res


def _run_world(args, cfg, tqdm) -> dict:
    from pslam.eval.metrics import map_scores, trajectory_scores
    from pslam.eval.runs import run_sim

    bar = []                      # created on the first step, so a bad world gives no empty bar

    def progress(k):
        if not bar:
            bar.append(tqdm(desc=f"slam {args.source}", unit="step"))
        bar[0].update(k)

    try:
        r = run_sim(args.source, cfg, seed=args.seed, max_steps=args.max_scans, route=args.route,
                    progress=progress)
    finally:
        if bar:
            bar[0].close()
    t = np.arange(r.n_scans) * r.extra["control_period"]
    s = trajectory_scores(r.timestamps, r.poses, t, r.truth)
    d = trajectory_scores(t, r.odometry, t, r.truth)
    g = r.slam.best_map
    maps = {f"tolerance_{k}": map_scores(g.occupied(), g.spec, r.world_occupied, r.world_spec,
                                         tolerance_cells=k).as_dict() for k in (0, 1)}
    # the same, restricted to the part of the world the robot observed (known cells, dilated by 2)
    region = observed_region(g, r.world_spec)
    for k in (0, 1):
        maps[f"observed_tolerance_{k}"] = map_scores(g.occupied(), g.spec, r.world_occupied,
                                                     r.world_spec, tolerance_cells=k,
                                                     region=region).as_dict()
    info = {"world": r.world_name, "route": r.extra["route"], "steps": r.n_scans,
            "particles": cfg.n_particles, "seed": args.seed, "ms_per_scan": round(r.ms_per_scan, 3),
            "real_time_factor": round(r.n_scans * r.extra["control_period"] / max(r.seconds, 1e-9), 2)}
    metrics = {"run": info, "slam": s.as_dict(), "dead_reckoning": d.as_dict(), "map": maps,
               "summary": {"ate_m": round(s.ate_m, 4), "dead_reckoning_ate_m": round(d.ate_m, 4),
                           "ate_ratio": round(d.ate_m / max(s.ate_m, 1e-12), 2),
                           "rpe_trans_m": round(s.rpe_trans_m, 4), "rpe_rot_deg": round(s.rpe_rot_deg, 3),
                           "occupied_iou": round(maps["tolerance_0"]["iou"], 4),
                           "occupied_iou_tol1": round(maps["tolerance_1"]["iou"], 4),
                           "observed_occupied_iou": round(maps["observed_tolerance_0"]["iou"], 4),
                           "observed_occupied_iou_tol1": round(maps["observed_tolerance_1"]["iou"], 4)}}
    from pslam.io.tum import Trajectory
    return {"slam": r.slam, "timestamps": r.timestamps, "poses": r.poses, "online": r.online_poses,
            "odometry": r.odometry, "ref": Trajectory(t, r.truth), "colors": True, "metrics": metrics}


def observed_region(grid, spec, dilate_cells: int = 2) -> np.ndarray:
    """Cells of ``spec`` that ``grid`` has observed (free or occupied), dilated by a few cells."""
    import cv2

    from pslam.eval.metrics import resample_to

    known = resample_to(grid.tri_state() >= 0, grid.spec, spec)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate_cells + 1, 2 * dilate_cells + 1))
    return cv2.dilate(known.astype(np.uint8), k).astype(bool)


def _rtf(ts, seconds) -> float:
    ts = np.asarray(ts, float)
    span = float(ts.max() - ts.min()) if len(ts) else 0.0
    return round(span / max(seconds, 1e-9), 2)


# --------------------------------------------------------------------------- outputs

def _write_outputs(out: Path, res: dict) -> list[Path]:
    import cv2

    from pslam.io.rosmap import write_ros_map
    from pslam.io.tum import write_tum

    slam = res["slam"]
    ts = res["timestamps"]
    written = [write_tum(out / "trajectory.tum", ts, res["poses"]),
               write_tum(out / "trajectory_online.tum", ts, res["online"]),
               write_tum(out / "odometry.tum", ts, res["odometry"])]
    grid = slam.best_map
    sub = grid.observed_bounds()
    prob = grid.crop(grid.probability(), sub)
    tri = grid.crop(grid.tri_state(), sub)
    img = np.full(tri.shape, 205, np.uint8)
    known = tri >= 0
    img[known] = np.clip(255.0 * (1.0 - prob[known]), 0, 255).astype(np.uint8)
    img = np.ascontiguousarray(np.flipud(img))
    cv2.imwrite(str(out / "map.png"), img)
    written.append(out / "map.png")
    yml, pgm = write_ros_map(out / "map", tri, sub)
    written += [yml, pgm]
    # trajectory overlay
    rgb = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)

    def draw(poses, colour):
        px = sub.world_to_pixel(np.asarray(poses)[:, :2])
        pts = np.stack([px[:, 0], sub.height - 1 - px[:, 1]], 1)
        pts = np.round(pts).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(rgb, [pts], False, colour, 1, cv2.LINE_AA)

    if res.get("ref") is not None:
        draw(res["ref"].poses, (0, 160, 0))
    draw(res["poses"], (0, 0, 255))
    cv2.imwrite(str(out / "trajectory.png"), rgb)
    written.append(out / "trajectory.png")
    tex = slam.texture
    if res.get("colors") and tex is not None and tex.has_data:
        tex.fit(grid.spec)
        timg = grid.crop(tex.image(), sub)
        cv2.imwrite(str(out / "texture.png"), np.ascontiguousarray(np.flipud(timg)[:, :, ::-1]))
        written.append(out / "texture.png")
    if res.get("metrics"):
        (out / "metrics.json").write_text(json.dumps(res["metrics"], indent=1))
        written.append(out / "metrics.json")
    return written


if __name__ == "__main__":   # stand-alone shim until pslam.cli.main registers us
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="pslam")
    register(ap.add_subparsers(dest="command", required=True))
    a = ap.parse_args()
    try:
        sys.exit(a.handler(a))
    except ValueError as e:
        print(f"pslam: error: {e}", file=sys.stderr)
        sys.exit(2)
