"""``pslam drive`` and ``pslam worlds``: run the simulator with a scripted driver and save the render."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pslam.cli.common import add_overwrite_option, output_folder
from pslam.io.json_out import to_json


def register(sub) -> None:
    p = sub.add_parser("drive", help="drive the robot through a world and save a rendered PNG and video",
                       description="Drive the robot with a scripted driver (wall follower or random walk) "
                                   "and write the last frame (PNG), a video (MP4) and a summary (JSON).")
    p.add_argument("world", nargs="?", default="office",
                   help="built-in world name, world YAML/JSON, ROS map YAML, or 'random' (default: office)")
    p.add_argument("--out", default="out/drive", help="output folder (default: out/drive)")
    add_overwrite_option(p)
    p.add_argument("--steps", type=int, default=None,
                   help="control steps of 0.1 s (default: until the route ends, at most 8000; 600 for wall/random)")
    p.add_argument("--driver", choices=("route", "wall", "random"), default=None,
                   help="route: follow one of the world's named routes (privileged true pose); wall: lidar wall "
                        "follower; random: random walk (default: route when the world has routes, else wall)")
    p.add_argument("--route", default=None, help="route name for --driver route (default: tour, or the first route)")
    p.add_argument("--side", choices=("left", "right"), default="left", help="wall follower's side")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    p.add_argument("--video-every", type=int, default=2, metavar="K",
                   help="write every K-th frame to the video, 0 for no video (default: 2)")
    p.add_argument("--noiseless", action="store_true", help="turn off all sensor noise")
    p.set_defaults(handler=run_drive)
    w = sub.add_parser("worlds", help="list the built-in worlds")
    w.set_defaults(handler=run_worlds)


def run_drive(args) -> int:
    from pslam.cli.common import CommandError

    if args.steps is not None and args.steps < 1:
        raise CommandError(f"--steps must be >= 1, got {args.steps}")
    if args.video_every < 0:
        raise CommandError(f"--video-every must be >= 0 (0: no video), got {args.video_every}")
    with output_folder(args, "drive") as run:         # --out checked before the drive
        print(to_json(_drive(args, run.staging)))
    return 0


def _drive(args, out: Path) -> dict:
    """Drive as ``args`` say; write ``drive.png``, ``drive.mp4`` and ``summary.json`` into ``out``
    and return the summary."""
    import cv2
    from tqdm import tqdm

    from pslam.cli.common import CommandError
    from pslam.eval.routes import choose_route, route_follower
    from pslam.io.atomic import write_image_atomic, write_text_atomic
    from pslam.sim.drivers import RandomWalk, WallFollower
    from pslam.sim.slam_env import PSlamEnv

    env = PSlamEnv(args.world, config={"noise": not args.noiseless}, render_mode="rgb_array")
    obs, info = env.reset(seed=args.seed)
    angles = env.lidar.config.angles()
    routes = env.world.routes
    kind = args.driver or ("route" if routes else "wall")
    if kind == "route":
        if not routes:
            raise CommandError(f"world '{env.world.name}' has no routes: use --driver wall or random")
        _, waypoints = choose_route(env.world, args.route)
        driver = route_follower(env, waypoints)
        steps = args.steps or 8000
    else:
        driver = (WallFollower(angles, side=args.side) if kind == "wall"
                  else RandomWalk(angles, np.random.default_rng(args.seed)))
        steps = args.steps or 600
    video = None
    total_reward, collisions = 0.0, 0
    path_length, last = 0.0, info["pose"][:2].copy()
    bar = tqdm(range(steps), desc=f"drive {env.world.name} ({kind})", unit="step")
    try:                                # the video file and the bar are closed on an error or Ctrl-C too
        for t in bar:
            obs, reward, terminated, truncated, info = env.step(driver(obs, info))
            total_reward += reward
            collisions += int(info["collision"])
            path_length += float(np.hypot(*(info["pose"][:2] - last)))
            last = info["pose"][:2].copy()
            if args.video_every and t % args.video_every == 0:
                frame = env.render()
                if video is None:
                    h, w = frame.shape[:2]
                    video = cv2.VideoWriter(str(out / "drive.mp4"), cv2.VideoWriter_fourcc(*"mp4v"),
                                            env.metadata["render_fps"] / args.video_every, (w, h))
                video.write(frame[:, :, ::-1])
            if kind == "route" and driver.done:
                bar.close()
                break
    finally:
        bar.close()
        if video is not None:
            video.release()
    frame = env.render()
    write_image_atomic(out / "drive.png", np.ascontiguousarray(frame[:, :, ::-1]))
    summary = {
        "world": env.world.name, "steps": t + 1, "seed": args.seed, "driver": kind,
        "path_length_m": round(path_length, 3), "seen_area_m2": round(info["seen_area"], 3),
        "floor_area_m2": round(env.coverage.floor_area, 3), "total_reward": round(total_reward, 3),
        "collision_steps": collisions, "final_pose": [round(float(v), 4) for v in info["pose"]],
    }
    write_text_atomic(out / "summary.json", to_json(summary, indent=1))
    return summary


def run_worlds(args) -> int:
    from pslam.sim.world.loading import WORLDS_DIR, load_world

    for path in sorted(WORLDS_DIR.glob("*.yaml")):
        w = load_world(path)
        x0, y0, x1, y1 = w.bounds
        print(f"{path.stem:12s} {x1 - x0:5.1f} m x {y1 - y0:5.1f} m  {len(w.segments()):4d} wall pieces  "
              f"poses: {', '.join(w.poses)}  {w.description.splitlines()[0] if w.description else ''}")
    return 0
