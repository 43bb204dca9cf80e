"""The P-SLAM paper's two experiments, end to end (``pslam reproduce``).

* ``office``: the P-SLAM agent (RBPF + structure prediction) explores the office from the marked
  start with the prediction-aware frontier explorer until no frontier is left; the wing behind the
  posts can only be glimpsed (the explorer looks through from viewpoints) and predicted, with
  chained prediction (``PredictorConfig.chain``: hypotheses extend hypotheses).
* ``l-corridor``: the Pioneer 3-DX experiment: the robot is driven along the corridor from A via
  B to C (the world's ``A_to_C`` route) while P-SLAM maps and predicts ahead, with corridor
  continuation (``PredictorConfig.corridor``, 6 m), which predicts the second leg before the corner.

Reference: Chang, Lee, Lu, Hu, "P-SLAM: Simultaneous Localization and Mapping With
Environmental-Structure Prediction", IEEE T-RO 23(2), 2007 (the office simulation and the
L-corridor experiment).
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pslam.io.json_out import to_json

#: Output files of :func:`reproduce` (``run.mp4`` only with a video).
OUTPUTS = ("map.png", "trajectory.png", "trajectory_est.tum", "trajectory_true.tum", "map.yaml", "map.pgm",
           "metrics.md", "metrics.json")

EXPERIMENTS = {
    # explored until no frontier is left (an unpredicted wing frontier makes the explorer look
    # through the posts), with chained prediction so that the wing is filled beyond the part glimpsed,
    # and the building outline (seeds 0-5: 6.5 -> 3.5 m2 predicted outside the building on average,
    # travel to 85 % combined coverage 25.2 -> 24.0 m)
    "office": {"env": "PSlam/Office-Explore-v0", "explorer": "prediction-aware", "route": None,
               "config": {"coverage_goal": 1.0, "predictor": {"chain": True, "outline_gap_m": 3.0}}},
    # the whole route is driven: no termination at the coverage goal
    # without the exploration envs' wall-end fallback (with it, registration continues the corridor
    # through the unseen wall behind the start and beyond the outer wall: first-prediction hit rate
    # 0.81, the one resolved hypothesis retired); with corridor continuation, 6 m beyond the mouth
    # (registration alone predicts nothing on this route: leg 2 has no second copy in the map;
    # continued, leg 2 is predicted before the corner, python benchmarks/l_corridor_leg2.py)
    "l-corridor": {"env": "PSlam/LCorridor-Explore-v0", "explorer": "route", "route": "A_to_C",
                   "config": {"coverage_goal": 1.0,
                              "predictor": {"ends_fallback": False, "corridor": {"length_m": 6.0}}}},
}



def reproduce(experiment: str, out, *, particles: int = 30, seed: int = 0, max_steps: int | None = None,
              lidar_range: float | None = None, predictor: dict | None = None, video_every: int = 3,
              command: str = "") -> dict:
    """Run ``experiment`` (a key of :data:`EXPERIMENTS`) and write its files into ``out``, each atomically.

    ``lidar_range`` (m) replaces the simulator's lidar range; ``predictor`` holds
    ``PredictorConfig`` overrides on top of the experiment's; ``video_every``: keep every K-th
    frame for ``run.mp4`` (0: no video); ``command`` is the command line named in ``metrics.md``.
    Returns the metrics (also in ``metrics.json``) with ``"table"``: the lines of ``metrics.md``.
    """
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)
    from pslam.eval.episodes import run_exploration
    from pslam.eval.metrics import ate
    from pslam.eval.visualize import PRED_FREE, PRED_OCC, legend, map_image
    from pslam.io.atomic import atomic_path, write_image_atomic, write_text_atomic
    from pslam.io.rosmap import write_ros_map
    from pslam.io.tum import write_tum

    exp = EXPERIMENTS[experiment]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    render = "rgb_array" if video_every else None
    config = {"particles": particles, **exp["config"]}
    config["predictor"] = {**config.get("predictor", {}), **(predictor or {})}
    if lidar_range is not None:
        config["sim"] = {"lidar": {"range_max": lidar_range}}
    env = gym.make(exp["env"], render_mode=render, config=config)
    res = run_exploration(env, exp["explorer"], seed=seed, max_steps=max_steps, progress=True,
                          frame_every=video_every, route=exp["route"])
    base = env.unwrapped
    observed, predicted, spec = base.agent.combined()
    truth_walls = base.truth == 1

    # the paper's figure: the map with predictions overlaid
    scale = max(1.0, 900.0 / observed.shape[1])
    fig = map_image(observed, predicted, spec, scale, {"estimate": (res.trajectory_est[:, :2], (40, 90, 220))})
    fig = legend(fig, [("observed wall", (0, 0, 0)), ("free", (255, 255, 255)), ("predicted wall", PRED_OCC),
                       ("predicted free", PRED_FREE), ("estimated path", (40, 90, 220))])
    write_image_atomic(out / "map.png", np.ascontiguousarray(fig[:, :, ::-1]))
    # trajectories over the true walls
    traj = map_image(np.where(truth_walls, 1, np.where(base.truth == 0, 0, -1)).astype(np.int8), None, spec, scale,
                     {"dead reckoning": (res.trajectory_odom[:, :2], (150, 150, 150)),
                      "true": (res.trajectory_true[:, :2], (40, 160, 60)),
                      "estimate": (res.trajectory_est[:, :2], (40, 90, 220))})
    traj = legend(traj, [("true", (40, 160, 60)), ("P-SLAM estimate", (40, 90, 220)),
                         ("dead reckoning (encoders + gyro)", (150, 150, 150))])
    write_image_atomic(out / "trajectory.png", np.ascontiguousarray(traj[:, :, ::-1]))
    t = np.arange(len(res.trajectory_est)) * base.sim.control_period
    write_tum(out / "trajectory_est.tum", t, res.trajectory_est)
    write_tum(out / "trajectory_true.tum", t, res.trajectory_true)
    fine, fine_spec = base.agent.tri_state()
    write_ros_map(out / "map", fine, fine_spec)
    if res.frames:
        h, w = res.frames[0].shape[:2]
        with atomic_path(out / "run.mp4") as tmp:
            video = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"),
                                    base.metadata["render_fps"] / video_every, (w, h))   # real time
            try:
                for f in res.frames:
                    video.write(np.ascontiguousarray(f[:, :, ::-1]))
            finally:
                video.release()

    m = res.metrics()
    m["dead_reckoning_ate_m"] = round(ate(res.trajectory_odom, res.trajectory_true), 4)
    m["particles"] = particles
    m["experiment"] = experiment
    m["world"] = base.sim.world.name
    m["lidar_range_m"] = float(base.sim.lidar_config.range_max)
    m.update(unreachable_scores(base.truth, base.reachable, observed, predicted, spec.cell_area))
    rows = [
        ("steps", m["steps"]), ("travel (m)", m["travel_m"]),
        ("coverage of reachable floor, combined / observed",
         f"{m['final_coverage']:.3f} / {m['final_coverage_observed']:.3f}"),
        ("ATE P-SLAM / dead reckoning (m)", f"{m['ate_m']:.3f} / {m['dead_reckoning_ate_m']:.3f}"),
        ("first-prediction hit rate (predicted cells later observed that agreed)",
         "n/a" if m["first_prediction_hit_rate"] is None
         else f"{m['first_prediction_hit_rate']:.3f} of {m['cells_scored']} cells"),
        ("hypotheses active / confirmed / retired",
         " / ".join(str(m["hypotheses"].get(k, 0)) for k in ("active", "confirmed", "retired"))),
        ("hypothesis hit rate", "n/a" if m["hypothesis_hit_rate"] is None else f"{m['hypothesis_hit_rate']:.3f}"),
        ("explored / predicted area (m²)", f"{m['explored_area_m2']:.1f} / {m['predicted_area_m2']:.1f}"),
        ("unreachable floor predicted (m² of m²), share right", f"{m['unreachable_floor_predicted_m2']} of "
         f"{m['unreachable_floor_m2']}, " + ("n/a" if m["unreachable_prediction_accuracy"] is None
                                             else f"{m['unreachable_prediction_accuracy']:.3f}")),
        ("unreachable footprint (floor and walls) predicted: share right, walls among it (m²)",
         ("n/a" if m["unreachable_prediction_precision"] is None
          else f"{m['unreachable_prediction_precision']:.3f}") + f", {m['unreachable_walls_predicted_m2']}"),
        ("predicted beyond the building's outer walls (m²)", m["predicted_outside_m2"]),
        ("unreachable space's outer walls ever observed", "n/a" if m["unreachable_outer_walls_observed"] is None
         else f"{m['unreachable_outer_walls_observed']:.3f}"),
        ("unreachable floor within the observed extent predicted (m² of m² never observed), footprint share right",
         f"{m['unreachable_floor_in_extent_predicted_m2']} of {m['unreachable_floor_in_extent_unseen_m2']}, "
         + ("n/a" if m["unreachable_in_extent_precision"] is None else f"{m['unreachable_in_extent_precision']:.3f}")),
        ("travel to 85 % combined coverage (m)",
         "n/a (not reached)" if m["travel_to_85_combined_m"] is None else m["travel_to_85_combined_m"]),
    ]
    md = [f"# pslam reproduce {experiment}", "",
          f"`{command or 'pslam reproduce ' + experiment}`; explorer: {exp['explorer']}, "
          f"{res.seconds:.0f} s wall time.", "",
          "| metric | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    write_text_atomic(out / "metrics.json", to_json(m, indent=1))
    write_text_atomic(out / "metrics.md", "\n".join(md) + "\n")
    m["table"] = md
    m["video"] = bool(res.frames)
    return m


def unreachable_scores(truth, reachable, observed, predicted, cell_area: float) -> dict:
    """How the space the robot cannot enter (the office's barred wing) was predicted, on the
    combined map's raster: ``truth`` (int8 tri-state of the world, -1 outside the building),
    ``reachable`` (bool), ``observed`` / ``predicted`` (int8, -1 unknown / none); areas in m².

    * ``unreachable_floor_m2`` / ``unreachable_floor_predicted_m2``: the unreachable floor, and the
      part of it predicted while unobserved; ``unreachable_prediction_accuracy``: the share of
      that part predicted *free* — floor cells alone, so a flood of predicted floor through the
      unseen walls scores 1.0;
    * ``unreachable_prediction_precision``: the share right of every cell predicted while
      unobserved on the unreachable footprint, its walls included (wall cells within two cells
      of unreachable floor); ``unreachable_walls_predicted_m2``: the wall cells among them;
    * ``predicted_outside_m2``: predicted cells outside the building (``truth`` -1);
    * ``unreachable_outer_walls_observed``: the share of the unreachable space's outer walls (wall
      cells within two cells of both its floor and the outside) ever observed. Where it is near 0,
      nothing the robot saw says where that space ends, and no predictor can stop at its walls
      except by a prior on its size;
    * ``unreachable_floor_in_extent_m2`` / ``..._unseen_m2`` / ``..._predicted_m2`` /
      ``unreachable_in_extent_precision``: the same floor, its part never observed, its predicted
      part and the footprint share right, restricted to the observed extent (the bounding box of the
      observed cells): the part of the space the observations bound.
    """
    floor = (truth == 0) & ~np.asarray(reachable, bool)
    unseen = (observed < 0) & (predicted >= 0)
    walls = truth == 1
    near = cv2.dilate(floor.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    on_floor = floor & unseen
    footprint = (floor | (near & walls)) & unseen

    def share(mask):
        return round(float((predicted[mask] == truth[mask]).mean()), 4) if mask.any() else None

    outside = cv2.dilate((truth < 0).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    outer = walls & near & outside
    extent = np.zeros_like(floor)
    rr, cc = np.nonzero(observed >= 0)
    if len(rr):
        extent[rr.min():rr.max() + 1, cc.min():cc.max() + 1] = True
    return {"unreachable_floor_m2": round(float(floor.sum() * cell_area), 2),
            "unreachable_floor_predicted_m2": round(float(on_floor.sum() * cell_area), 2),
            "unreachable_prediction_accuracy": share(on_floor),
            "unreachable_prediction_precision": share(footprint),
            "unreachable_walls_predicted_m2": round(float((footprint & walls).sum() * cell_area), 2),
            "predicted_outside_m2": round(float(((truth < 0) & unseen).sum() * cell_area), 2),
            "unreachable_outer_walls_observed": round(float((observed[outer] >= 0).mean()), 4) if outer.any() else None,
            "unreachable_floor_in_extent_m2": round(float((floor & extent).sum() * cell_area), 2),
            "unreachable_floor_in_extent_unseen_m2": round(float((floor & extent & (observed < 0)).sum()
                                                                 * cell_area), 2),
            "unreachable_floor_in_extent_predicted_m2": round(float((on_floor & extent).sum() * cell_area), 2),
            "unreachable_in_extent_precision": share(footprint & extent)}
