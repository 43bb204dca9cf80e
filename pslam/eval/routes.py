"""Scripted route drives: which of a world's routes to drive, and the loop that drives it.

* :func:`choose_route` — the route of a world that every scripted drive in :mod:`pslam.eval` uses
  (prediction runs, SLAM runs, ``explorer="route"`` episodes): the named one, else ``tour``, else
  the world's first route.
* :func:`route_follower` — a :class:`~pslam.sim.drivers.WaypointFollower` for an environment's robot.
* :func:`drive_route` — steps an environment that was just reset along the route, following the
  *true* pose (privileged, as the paper's Pioneer was driven), and yields every step's result.
"""
from __future__ import annotations

from collections.abc import Iterator

import numpy as np


def choose_route(world, name: str | None = None) -> tuple[str, np.ndarray]:
    """``(name, waypoints (W, 2))`` of the route to drive in ``world``: ``world.routes[name]`` if
    ``name`` is given, else its ``tour`` route, else its first route. ``ValueError`` when the world
    has no routes or none of that name."""
    routes = getattr(world, "routes", None) or {}
    if not routes:
        raise ValueError(f"world {world.name!r} has no scripted routes")
    if name is None:
        name = "tour" if "tour" in routes else next(iter(routes))
    elif name not in routes:
        raise ValueError(f"world {world.name!r} has no route {name!r} (routes: {', '.join(routes)})")
    return name, np.asarray(routes[name], float)


def route_follower(sim, waypoints):
    """A :class:`~pslam.sim.drivers.WaypointFollower` along ``waypoints`` with the robot limits and
    control period of ``sim`` (a :class:`~pslam.sim.slam_env.PSlamEnv`)."""
    from pslam.sim.drivers import WaypointFollower

    return WaypointFollower(waypoints, robot=sim.robot_params, control_period=sim.control_period)


def drive_route(env, follower, obs, info, max_steps: int, *,
                step_stop_action: bool = True) -> Iterator[tuple]:
    """Drive ``env`` (just reset; ``obs, info`` from its reset) with ``follower`` (a
    :class:`~pslam.sim.drivers.WaypointFollower`, steering from ``info["pose"]``) and yield each
    step's ``(obs, reward, terminated, truncated, info)``, for at most ``max_steps`` steps.

    The drive ends when the follower is done (after its last waypoint) or after ``max_steps``;
    ``follower.done`` tells which. ``step_stop_action``: whether the zero action the follower
    returns on reaching its last waypoint is still stepped (True: the recorded runs keep the scan
    taken at rest at the end of the route) or the drive ends before it (False: an exploration
    episode ends there). The consumer may stop earlier (e.g. on ``terminated``).
    """
    for _ in range(max_steps):
        action = follower(obs, info)
        if follower.done and not step_stop_action:
            return
        obs, reward, terminated, truncated, info = env.step(action)
        yield obs, reward, terminated, truncated, info
        if follower.done:
            return
