"""The pure-pursuit control law shared by the simulator's scripted
:class:`~pslam.sim.drivers.WaypointFollower` (true pose, world routes) and the agent's
:class:`~pslam.agent.navigation.planning.PathFollower` (estimated pose, planned paths).

Each follower picks its own *carrot* (the point it steers toward, ahead of the robot on the
route it follows) and decides when to turn on the spot; this module turns a pose and a carrot
into the velocity command, in physical units (m/s, rad/s):

* :func:`heading_error` — angle from the robot's heading to the carrot, wrapped to [-π, π);
* :func:`yaw_rate` — ``ω = gain·e``, its magnitude capped at ``max_rate`` and, with
  ``yaw_accel``, at ``sqrt(2·yaw_accel·|e|)`` (a turn at that rate can brake to a stop at
  ``e = 0`` with deceleration ``yaw_accel``, so it does not overshoot);
* :func:`forward_speed` — ``v = max(min(cruise, sqrt(2·accel·d) + creep), min_speed) ·
  (1 − |e| / turn_in_place)``: the cruise speed, slow enough to stop within ``d`` metres (the
  distance to where the robot must stand still) with deceleration ``accel``, never below
  ``min_speed``, and reduced as the heading error grows toward ``turn_in_place``.

The two followers use the same law with different parameters (see their docstrings); every
expression is evaluated in the same order as before the law was shared, so their commands are
bit-identical to the former inline code.
"""
from __future__ import annotations

import math

from pslam.core.geometry import wrap_angle


def heading_error(pose_xyt, target_xy) -> float:
    """Angle (rad, [-π, π)) from the heading of ``pose_xyt = (x, y, θ)`` to the point ``target_xy``."""
    x, y, th = (float(v) for v in pose_xyt)
    return float(wrap_angle(math.atan2(float(target_xy[1]) - y, float(target_xy[0]) - x) - th))


def yaw_rate(error: float, gain: float, max_rate: float, yaw_accel: float | None = None) -> float:
    """Yaw rate (rad/s) toward a heading error ``error`` (rad): ``gain·error`` with its magnitude
    capped at ``max_rate`` and, when ``yaw_accel`` (rad/s²) is given, at ``sqrt(2·yaw_accel·|error|)``."""
    e = abs(error)
    mag = min(gain * e, max_rate) if yaw_accel is None else min(gain * e, math.sqrt(2 * yaw_accel * e), max_rate)
    return math.copysign(mag, error)


def forward_speed(error: float, cruise: float, accel: float, stop_distance: float, turn_in_place: float,
                  min_speed: float = 0.0, creep: float = 0.0) -> float:
    """Forward speed (m/s) for heading error ``error`` (rad, ``|error| <= turn_in_place``): the cruise
    speed ``cruise``, capped so that deceleration ``accel`` (m/s²) stops the robot within
    ``stop_distance`` metres (plus ``creep`` m/s), at least ``min_speed``, times
    ``1 − |error| / turn_in_place``."""
    v = min(cruise, math.sqrt(2.0 * accel * max(stop_distance, 0.0)) + creep)
    return max(v, min_speed) * max(0.0, 1.0 - abs(error) / turn_in_place)
