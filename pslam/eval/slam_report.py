"""Scoring and writing a SLAM run (``pslam slam``): metrics against a reference, the map, the
trajectory overlay, the ROS map, the texture and the TUM files.

Trajectory metrics are those of :mod:`pslam.eval.metrics` (timestamp association, ATE without
alignment, RPE over 1 m of reference path); the map metrics of a simulated run compare the best
particle's occupied cells with the world's walls, over the whole world and over the part the
robot observed.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from pslam.eval.metrics import map_scores, match_poses, resample_to, trajectory_scores
from pslam.io.atomic import write_image_atomic, write_text_atomic
from pslam.io.json_out import to_json


class ReferenceMismatchError(ValueError):
    """A reference trajectory whose timestamps do not match the estimate's (another log's, another clock)."""


def require_matching_reference(t_est, t_ref, est_name: str, ref_name: str, max_dt: float = 0.02) -> str:
    """How the estimate's poses will be matched with the reference (:func:`~pslam.eval.metrics.match_poses`):
    ``"time"``, or ``"order"`` (printed as a note: a log with one constant time stamp or a clock that
    runs backwards). A :class:`ReferenceMismatchError` when fewer than half of the poses associate by
    time (a reference of another log, or another clock) or, by order, the reference is shorter."""
    try:
        ie, _, how = match_poses(t_est, t_ref, max_dt)
    except ValueError as e:
        raise ReferenceMismatchError(f"{ref_name}: {e}; is it the reference of another log?") from None
    if how == "order":
        print(f"note: {est_name} or {ref_name} has no usable time stamps (one constant value, or a clock "
              f"running backwards): poses are matched with the reference by order", file=sys.stderr)
    elif len(ie) < 0.5 * len(t_est):
        raise ReferenceMismatchError(f"{ref_name}: only {len(ie)} of the {len(t_est)} poses of {est_name} have a "
                                     f"reference pose within {max_dt:g} s; is it the reference of another log?")
    return how


def log_run_metrics(r, ref, source: str, seed: int, log=None) -> tuple[dict, dict | None]:
    """``(run info, metrics or None)`` of a :func:`~pslam.eval.runs.run_log` result ``r`` scored
    against the reference trajectory ``ref`` (``None``: no metrics). With the run's ``log``
    (:class:`~pslam.io.carmen.CarmenLog`) also the revisit consistency of the estimate and of the
    reference (:func:`pslam.eval.consistency.score_on_log`): a reference of a real log is another
    SLAM system's output, and this score needs no ground truth (docs/slam.md)."""
    info = {"source": str(source), "scans": r.n_scans, "particles": r.slam.config.n_particles,
            "seed": seed, "ms_per_scan": round(r.ms_per_scan, 3),
            "real_time_factor": _rtf(r.timestamps, r.seconds), "resamples": r.slam.n_resamples}
    if ref is None:
        return info, None
    s = trajectory_scores(r.timestamps, r.poses, ref.timestamps, ref.poses)
    so = trajectory_scores(r.timestamps, r.online_poses, ref.timestamps, ref.poses)
    d = trajectory_scores(r.timestamps, r.odometry, ref.timestamps, ref.poses)
    out = {"run": info, "slam": s.as_dict(), "slam_online": so.as_dict(), "dead_reckoning": d.as_dict(),
           "summary": {"ate_m": round(s.ate_m, 4), "ate_aligned_m": round(s.ate_aligned_m, 4),
                       "matching": s.matching, "rpe_trans_m": round(s.rpe_trans_m, 4),
                       "rpe_rot_deg": round(s.rpe_rot_deg, 3), "ms_per_scan": info["ms_per_scan"]}}
    if log is not None:
        from pslam.eval.consistency import score_on_log
        c = {k: v.as_dict() for k, v in score_on_log(log, ref, {"slam": (r.timestamps, r.poses)}).items()}
        out["revisit_consistency"] = c
        out["summary"]["revisit_mean_mm"] = c["slam"]["mean_mm"]
        out["summary"]["reference_revisit_mean_mm"] = c["reference"]["mean_mm"]
    return info, out


def sim_run_metrics(r, seed: int) -> dict:
    """Metrics of a :func:`~pslam.eval.runs.run_sim` result ``r`` against the simulator's true
    pose and the world's walls (whole world and observed region, 0- and 1-cell tolerance)."""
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
            "particles": r.slam.config.n_particles, "seed": seed, "ms_per_scan": round(r.ms_per_scan, 3),
            "real_time_factor": round(r.n_scans * r.extra["control_period"] / max(r.seconds, 1e-9), 2)}
    return {"run": info, "slam": s.as_dict(), "dead_reckoning": d.as_dict(), "map": maps,
            "summary": {"ate_m": round(s.ate_m, 4), "dead_reckoning_ate_m": round(d.ate_m, 4),
                        "ate_ratio": round(d.ate_m / max(s.ate_m, 1e-12), 2),
                        "rpe_trans_m": round(s.rpe_trans_m, 4), "rpe_rot_deg": round(s.rpe_rot_deg, 3),
                        "occupied_iou": round(maps["tolerance_0"]["iou"], 4),
                        "occupied_iou_tol1": round(maps["tolerance_1"]["iou"], 4),
                        "observed_occupied_iou": round(maps["observed_tolerance_0"]["iou"], 4),
                        "observed_occupied_iou_tol1": round(maps["observed_tolerance_1"]["iou"], 4)}}


def observed_region(grid, spec, dilate_cells: int = 2) -> np.ndarray:
    """Cells of ``spec`` that ``grid`` has observed (free or occupied), dilated by a few cells."""
    import cv2

    known = resample_to(grid.tri_state() >= 0, grid.spec, spec)
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate_cells + 1, 2 * dilate_cells + 1))
    return cv2.dilate(known.astype(np.uint8), k).astype(bool)


def _rtf(ts, seconds) -> float:
    ts = np.asarray(ts, float)
    span = float(ts.max() - ts.min()) if len(ts) else 0.0
    return round(span / max(seconds, 1e-9), 2)


def write_slam_outputs(out: Path, res: dict) -> list[Path]:
    """Write a run's files into ``out`` (which must exist), each atomically, and return their paths.

    ``res``: ``slam`` (the filter), ``timestamps``, ``poses`` (the estimate), ``online``,
    ``odometry``, ``ref`` (a :class:`~pslam.io.tum.Trajectory` or ``None``), ``colors`` (write
    the texture), ``metrics`` (written as ``metrics.json`` when not ``None``)."""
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
    write_image_atomic(out / "map.png", img)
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
    write_image_atomic(out / "trajectory.png", rgb)
    written.append(out / "trajectory.png")
    tex = slam.texture
    if res.get("colors") and tex is not None and tex.has_data:
        tex.fit(grid.spec)
        timg = grid.crop(tex.image(), sub)
        write_image_atomic(out / "texture.png", np.ascontiguousarray(np.flipud(timg)[:, :, ::-1]))
        written.append(out / "texture.png")
    if res.get("metrics"):
        write_text_atomic(out / "metrics.json", to_json(res["metrics"], indent=1))
        written.append(out / "metrics.json")
    return written
