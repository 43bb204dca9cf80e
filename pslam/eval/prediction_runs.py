"""Runs for the prediction evaluation (:mod:`pslam.eval.hitrate`): scans with known sensor poses.

A *run* (:class:`RunData`) is either the simulator driven along a world route with exact sensors
(:func:`simulate_run`; ``noise=False``, ``info["pose"]`` is the true pose) or a CARMEN log with its
corrected poses (:func:`carmen_run`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pslam.eval.routes import choose_route, drive_route, route_follower


@dataclass
class RunData:
    """Scans with known poses. ``poses``: ``(N, 3)`` sensor poses (x, y, θ; world frame, m, rad);
    ``ranges``: ``(N, B)`` metres (``>= max_range`` = no return, 0 = invalid); ``angles``: ``(B,)``
    beam angles (rad, CCW from the sensor heading). ``world``: the simulated world (for ground truth)
    or None. ``bounds``: ``(xmin, ymin, xmax, ymax)`` for a fixed map extent, or None."""

    name: str
    poses: np.ndarray
    ranges: np.ndarray
    angles: np.ndarray
    max_range: float
    world: object | None = None
    bounds: tuple | None = None
    route: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.poses)


def simulate_run(world="office", waypoints=None, lidar: dict | None = None, max_steps: int = 8000,
                 seed: int = 0, progress=None, route: str | None = None) -> RunData:
    """Drive ``world`` (name, path, or :class:`~pslam.sim.world.world.World`) along ``waypoints``
    (default: the route :func:`~pslam.eval.routes.choose_route` picks, ``route`` by name) with the
    :class:`~pslam.sim.drivers.WaypointFollower` and exact sensors, for at most ``max_steps`` steps;
    record the true poses and the lidar ranges of every step (including the reset scan)."""
    from pslam.sim.slam_env import PSlamEnv

    env = PSlamEnv(world, config={"noise": False, "lidar": dict(lidar or {})})
    route_src = "given"
    if waypoints is None:
        name, waypoints = choose_route(env.world, route)
        route_src = f"world.routes[{name!r}]"
    waypoints = np.asarray(waypoints, float)
    drv = route_follower(env, waypoints)
    obs0, info0 = env.reset(seed=seed)
    poses, ranges = [info0["pose"].copy()], [obs0["lidar_ranges"].copy()]
    n = 0
    for obs, _, _, _, info in drive_route(env, drv, obs0, info0, max_steps):
        poses.append(info["pose"].copy())
        ranges.append(obs["lidar_ranges"].copy())
        n += 1
        if progress is not None:
            progress(1)
    lidar_config = env.lidar.config
    return RunData(env.world.name, np.array(poses), np.array(ranges, np.float64), lidar_config.angles(),
                   float(lidar_config.range_max), env.world, tuple(env.world.bounds), waypoints,
                   {"route": route_src, "steps": n, "route_finished": bool(drv.done),
                    "lidar": {"num_beams": lidar_config.num_beams, "fov_deg": lidar_config.fov_deg,
                              "range_max": lidar_config.range_max}})


def carmen_run(path, max_scans: int | None = None, stride: int = 1, drop_no_return: bool = True) -> RunData:
    """A CARMEN log's laser scans with the poses they carry (corrected logs: the corrected poses).

    ``drop_no_return``: beams at or beyond the max range ("no return": glass, open doors, far
    space) are marked invalid (0) instead of clearing the map along their whole length, so that
    a window or an open door does not paint a fan of free space outside the building.
    """
    from pslam.io.carmen import read_carmen

    if int(stride) < 1:
        raise ValueError(f"stride must be >= 1, got {stride!r}")
    log = read_carmen(path, max_scans=max_scans)
    scans = log.scans[::int(stride)]
    n_beams = {len(s.ranges) for s in scans}
    if len(n_beams) != 1:
        raise ValueError(f"{path}: scans with different beam counts {sorted(n_beams)} are not supported")
    s0 = scans[0]
    name = Path(path).name.split(".")[0]
    ranges = np.array([s.ranges for s in scans], float)
    n_nr = int((ranges >= s0.max_range).sum())
    if drop_no_return:
        ranges[ranges >= s0.max_range] = 0.0
    return RunData(name, np.array([s.pose for s in scans], float), ranges,
                   np.asarray(s0.angles, float), float(s0.max_range), None, None, None,
                   {"scans": len(scans), "stride": stride, "no_return_beams": n_nr,
                    "no_return_dropped": bool(drop_no_return)})
