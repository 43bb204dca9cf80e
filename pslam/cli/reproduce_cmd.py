"""``pslam reproduce office|l-corridor``: the P-SLAM paper's two experiments, end to end.

* ``office``: the P-SLAM agent (RBPF + structure prediction) explores the office from the marked
  start with the prediction-aware frontier explorer until no frontier is left; the wing behind the
  posts can only be glimpsed (the explorer looks through from viewpoints) and predicted, with
  chained prediction (``PredictorConfig.chain``: hypotheses extend hypotheses).
* ``l-corridor``: the Pioneer 3-DX experiment: the robot is driven along the corridor from A via
  B to C (the world's ``A_to_C`` route) while P-SLAM maps and predicts ahead.

Writes into ``--out``: ``map.png`` (final map, predictions in their own colour, like the paper's
figure), ``trajectory.png`` (true, estimated and dead-reckoned paths), ``trajectory_est.tum`` /
``trajectory_true.tum``, ``map.yaml``/``map.pgm`` (observed map), ``run.mp4`` (the run), and
``metrics.md`` / ``metrics.json``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

EXPERIMENTS = {
    # explored until no frontier is left (an unpredicted wing frontier makes the explorer look
    # through the posts), with chained prediction so that the wing is filled beyond the part glimpsed
    "office": {"env": "PSlam/Office-Explore-v0", "explorer": "prediction-aware", "route": None,
               "config": {"coverage_goal": 1.0, "predictor": {"chain": True}}},
    # the whole route is driven: no termination at the coverage goal
    # the predictor's own defaults: with the exploration envs' wall-end fallback it continues the
    # corridor through the unseen wall behind the start and beyond the outer wall (first-prediction hit rate
    # 0.81, the one resolved hypothesis retired), without it it predicts nothing on this route
    "l-corridor": {"env": "PSlam/LCorridor-Explore-v0", "explorer": "route", "route": "A_to_C",
                   "config": {"coverage_goal": 1.0, "predictor": {"ends_fallback": False}}},
}


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="run the P-SLAM paper's experiments (office, l-corridor)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("experiment", choices=sorted(EXPERIMENTS), help="which experiment")
    p.add_argument("--out", default=None, help="output folder (default: out/reproduce-EXPERIMENT)")
    p.add_argument("--particles", type=int, default=30, help="RBPF particles (default: 30)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    p.add_argument("--max-steps", type=int, default=None, help="step limit (default: the env's)")
    p.add_argument("--lidar-range", type=float, default=None, metavar="M",
                   help="lidar max range in m (default: the simulator's 80 m; e.g. 4 for a Hokuyo URG-04LX, "
                        "so that the corridor ahead is unseen and predicted)")
    p.add_argument("--predictor", nargs="+", default=[], metavar="KEY=VALUE",
                   help="PredictorConfig overrides on top of the experiment's, e.g. ends_fallback=true")
    p.add_argument("--video-every", type=int, default=3, metavar="K",
                   help="keep every K-th frame for run.mp4; 0 for no video (default: 3)")
    p.set_defaults(handler=run_reproduce)


def run_reproduce(args) -> int:
    import cv2
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)
    from pslam.cli.common import CommandError, predictor_overrides
    from pslam.eval.episodes import run_exploration
    from pslam.eval.metrics import ate
    from pslam.eval.visualize import PRED_FREE, PRED_OCC, legend, map_image
    from pslam.io.rosmap import write_ros_map
    from pslam.io.tum import write_tum

    exp = EXPERIMENTS[args.experiment]
    if args.particles < 1:
        raise CommandError(f"--particles must be >= 1, got {args.particles}")
    if args.max_steps is not None and args.max_steps < 1:
        raise CommandError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.video_every < 0:
        raise CommandError(f"--video-every must be >= 0, got {args.video_every}")
    out = Path(args.out or f"out/reproduce-{args.experiment}")
    out.mkdir(parents=True, exist_ok=True)
    render = "rgb_array" if args.video_every else None
    config = {"particles": args.particles, **exp["config"]}
    config["predictor"] = {**config.get("predictor", {}), **predictor_overrides(args.predictor)}
    if args.lidar_range is not None:
        config["sim"] = {"lidar": {"range_max": args.lidar_range}}
    env = gym.make(exp["env"], render_mode=render, config=config)
    res = run_exploration(env, exp["explorer"], seed=args.seed, max_steps=args.max_steps, progress=True,
                          frame_every=args.video_every, route=exp["route"])
    base = env.unwrapped
    observed, predicted, spec = base.agent.combined()
    truth_walls = base.truth == 1

    # the paper's figure: the map with predictions overlaid
    scale = max(1.0, 900.0 / observed.shape[1])
    fig = map_image(observed, predicted, spec, scale, {"estimate": (res.trajectory_est[:, :2], (40, 90, 220))})
    fig = legend(fig, [("observed wall", (0, 0, 0)), ("free", (255, 255, 255)), ("predicted wall", PRED_OCC),
                       ("predicted free", PRED_FREE), ("estimated path", (40, 90, 220))])
    cv2.imwrite(str(out / "map.png"), fig[:, :, ::-1])
    # trajectories over the true walls
    traj = map_image(np.where(truth_walls, 1, np.where(base.truth == 0, 0, -1)).astype(np.int8), None, spec, scale,
                     {"dead reckoning": (res.trajectory_odom[:, :2], (150, 150, 150)),
                      "true": (res.trajectory_true[:, :2], (40, 160, 60)),
                      "estimate": (res.trajectory_est[:, :2], (40, 90, 220))})
    traj = legend(traj, [("true", (40, 160, 60)), ("P-SLAM estimate", (40, 90, 220)),
                         ("dead reckoning (encoders + gyro)", (150, 150, 150))])
    cv2.imwrite(str(out / "trajectory.png"), traj[:, :, ::-1])
    t = np.arange(len(res.trajectory_est)) * base.sim.control_period
    write_tum(out / "trajectory_est.tum", t, res.trajectory_est)
    write_tum(out / "trajectory_true.tum", t, res.trajectory_true)
    fine, fine_spec = base.agent.tri_state()
    write_ros_map(out / "map", fine, fine_spec)
    if res.frames:
        h, w = res.frames[0].shape[:2]
        video = cv2.VideoWriter(str(out / "run.mp4"), cv2.VideoWriter_fourcc(*"mp4v"),
                                base.metadata["render_fps"] / args.video_every, (w, h))   # real time
        for f in res.frames:
            video.write(np.ascontiguousarray(f[:, :, ::-1]))
        video.release()

    m = res.metrics()
    m["dead_reckoning_ate_m"] = round(ate(res.trajectory_odom, res.trajectory_true), 4)
    m["particles"] = args.particles
    m["experiment"] = args.experiment
    m["world"] = base.sim.world.name
    m["lidar_range_m"] = float(base.sim.lidar_config.range_max)
    unreachable = (base.truth == 0) & ~base.reachable
    wing_pred = unreachable & (observed < 0) & (predicted >= 0)
    m["unreachable_floor_m2"] = round(float(unreachable.sum() * spec.cell_area), 2)
    m["unreachable_floor_predicted_m2"] = round(float(wing_pred.sum() * spec.cell_area), 2)
    m["unreachable_prediction_accuracy"] = (
        round(float((predicted[wing_pred] == base.truth[wing_pred]).mean()), 4) if wing_pred.any() else None)
    (out / "metrics.json").write_text(json.dumps(m, indent=1))
    rows = [
        ("steps", m["steps"]), ("travel (m)", m["travel_m"]),
        ("coverage of reachable floor, combined / observed", f"{m['final_coverage']:.3f} / {m['final_coverage_observed']:.3f}"),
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
        ("travel to 85 % combined coverage (m)", m["travel_to_85_combined_m"]),
    ]
    options = ("" if args.lidar_range is None else f" --lidar-range {args.lidar_range:g}") + \
        ("" if not args.predictor else " --predictor " + " ".join(args.predictor))
    md = [f"# pslam reproduce {args.experiment}", "",
          f"`pslam reproduce {args.experiment} --particles {args.particles} --seed {args.seed}{options}`; "
          f"explorer: {exp['explorer']}, {res.seconds:.0f} s wall time.", "",
          "| metric | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in rows]
    (out / "metrics.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    print(f"\nwrote {out}/: map.png trajectory.png metrics.md metrics.json trajectory_*.tum map.yaml/pgm"
          + (" run.mp4" if res.frames else ""))
    return 0
