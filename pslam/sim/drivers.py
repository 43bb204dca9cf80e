"""Scripted drivers that produce the environment's actions (velocity mode, values in [-1, 1]).

* :class:`WallFollower` — reactive, from the lidar only: keeps a wall on one side.
* :class:`RandomWalk` — straight runs and random turns, backs off obstacles (seeded).
* :class:`WaypointFollower` — follows a list of world points using the *true* pose from
  ``info`` (privileged: for scripted routes in experiments, never for a learning agent).

Each driver is a callable ``driver(obs, info) -> action`` (float32 (2,)).
"""
from __future__ import annotations

import math

import numpy as np

from pslam.core.pure_pursuit import forward_speed, heading_error, yaw_rate


def _sector_min(ranges: np.ndarray, angles: np.ndarray, lo: float, hi: float, default: float) -> float:
    """Smallest valid range (m) among beams with angle in [lo, hi] rad (0.0 readings are invalid)."""
    sel = (angles >= lo) & (angles <= hi) & (ranges > 0)
    return float(ranges[sel].min()) if sel.any() else default


class WallFollower:
    """Keep a wall on ``side`` ("left" or "right") by steering into free space (the hand-on-wall rule).

    A beam direction is *passable* when no lidar point lies in the robot-wide strip (half width
    ``robot_radius + margin``) ahead along it for ``lookahead`` metres. With a wall within
    ``2·lookahead`` on the followed side, the robot heads for the passable direction closest to
    that side, so it hugs the wall, turns around corners and into wide doors, and turns away in
    dead ends (once boxed in, it keeps turning until the way straight ahead is free); with no wall
    near, it takes the passable direction closest to straight ahead. With nothing passable it turns
    on the spot. Speed drops near obstacles ahead.
    """

    def __init__(self, angles: np.ndarray, side: str = "left", lookahead: float = 1.2,
                 speed: float = 0.6, robot_radius: float = 0.267, margin: float = 0.13, gain: float = 1.2):
        if side not in ("left", "right"):
            raise ValueError(f"side: expected 'left' or 'right', got {side!r}")
        self.angles = np.asarray(angles, float)
        self.sign = 1.0 if side == "left" else -1.0
        self.lookahead, self.speed, self.gain = lookahead, speed, gain
        self.half_width = robot_radius + margin
        self._u = np.stack([np.cos(self.angles), np.sin(self.angles)], -1)    # candidate directions
        self._escaping = False

    def passable(self, ranges: np.ndarray) -> np.ndarray:
        """Boolean (N,): the strip ahead along beam i is free of lidar points."""
        r = np.where(ranges > 0, ranges, np.inf)
        ok = np.isfinite(r)
        pts = (r[ok, None] * self._u[ok])                                     # (M, 2) robot frame
        along = self._u @ pts.T                                               # (N, M)
        lateral = np.abs(self._u[:, :1] * pts[None, :, 1] - self._u[:, 1:] * pts[None, :, 0])
        hit = (along > 0) & (along < self.lookahead + self.half_width) & (lateral < self.half_width)
        return ~hit.any(axis=1)

    def __call__(self, obs, info=None) -> np.ndarray:
        r = np.asarray(obs["lidar_ranges"], float)
        passable = self.passable(r) & (np.abs(self.angles) <= math.radians(100))
        ahead = passable[np.abs(self.angles) <= 0.15]
        if self._escaping and ahead.size and ahead.all():
            self._escaping = False
        if self._escaping or not passable.any():          # boxed in: turn away until the way ahead is free
            self._escaping = True
            return np.array([0.0, -self.sign * 0.4], np.float32)
        valid = np.where(r > 0, r, np.inf)
        front = float(valid[np.abs(self.angles) <= 0.35].min(initial=np.inf))
        side = _sector_min(r, self.angles * self.sign, 0.35, 1.9, np.inf)
        cand = self.angles[passable]
        if side < 2 * self.lookahead:
            target = float(cand[np.argmax(cand * self.sign)])   # closest to the wall side
        else:
            target = float(cand[np.argmin(np.abs(cand))])       # closest to straight ahead
        turn = float(np.clip(self.gain * target / math.pi, -0.5, 0.5))
        if abs(target) > 1.0:                                 # sharp turn: on the spot
            return np.array([0.0, turn], np.float32)
        v = self.speed * float(np.clip((front - 0.4) / 1.5, 0.15, 1.0)) * (1.0 - abs(target) / 1.5)
        return np.array([v, turn], np.float32)


class RandomWalk:
    """Drive straight for a random time, then turn by a random angle; back off near obstacles."""

    def __init__(self, angles: np.ndarray, rng: np.random.Generator, speed: float = 0.6,
                 min_clearance: float = 0.7):
        self.angles = np.asarray(angles, float)
        self.rng, self.speed, self.min_clearance = rng, speed, min_clearance
        self._turn_steps = 0
        self._turn = 0.0

    def __call__(self, obs, info=None) -> np.ndarray:
        r = np.asarray(obs["lidar_ranges"], float)
        if self._turn_steps > 0:
            self._turn_steps -= 1
            return np.array([0.0, self._turn], np.float32)
        front = _sector_min(r, self.angles, -0.5, 0.5, np.inf)
        if front < self.min_clearance or self.rng.random() < 0.02:
            self._turn = float(self.rng.choice([-0.5, 0.5]))
            self._turn_steps = int(self.rng.integers(5, 25))
            return np.array([0.0, self._turn], np.float32)
        return np.array([self.speed, 0.0], np.float32)


class WaypointFollower:
    """Drive the straight legs between ``waypoints`` ``(W, 2)`` (world metres) using ``info["pose"]``.

    The robot tracks each *leg* (the segment from the previous waypoint, or from where it started,
    to the next one), not just the next point: it steers toward a point ``lookahead`` metres ahead
    of its projection on the leg (never beyond the leg's end), so it returns to the leg's line
    after a disturbance and does not cut corners. At a waypoint where the route turns by more
    than ``corner`` rad (and at the last one) it brakes to a stop in time for the robot's
    acceleration limits, then turns on the spot until it faces the next leg (within
    ``align_tolerance`` rad) before driving on; the yaw rate is shaped by the yaw acceleration
    limit so that the turn does not overshoot (the law of :mod:`pslam.core.pure_pursuit`, with
    ``yaw_accel = 0.7·max_yaw_accel``, ``max_rate = 0.6·max_yaw_rate``, braking at ``0.8·max_accel``
    and a 0.05 m/s floor). A waypoint counts as reached within ``tolerance``
    metres (or when the robot has passed its end of the leg within twice that). ``done`` becomes
    True after the last waypoint; the action is then zero.

    Args:
        waypoints: ``(W, 2)`` world points (e.g. ``world.routes["tour"]``).
        speed: cruise speed as a fraction of ``robot.max_speed`` (the action's first entry).
        tolerance: metres within which a waypoint counts as reached.
        turn_in_place: while driving, a heading error above this (rad) stops the robot to turn.
        gain: heading gain (1/s) of the proportional yaw-rate control near zero error.
        lookahead: metres ahead of the projection on the leg that the robot steers toward.
        corner: a turn at a waypoint above this (rad) makes the robot stop there.
        align_tolerance: heading error (rad) below which a stopped robot starts driving.
        robot: the robot's :class:`~pslam.sim.robot.RobotParams` (default: the env's default),
            for its speed and acceleration limits.
        control_period: seconds per env step (the env's ``control_period``).
    """

    def __init__(self, waypoints, speed: float = 0.5, tolerance: float = 0.1,
                 turn_in_place: float = 0.6, gain: float = 2.5, lookahead: float = 0.5,
                 corner: float = 0.35, align_tolerance: float = 0.08, robot=None,
                 control_period: float = 0.1):
        from pslam.sim.robot import RobotParams
        self.waypoints = np.asarray(waypoints, float).reshape(-1, 2)
        if not len(self.waypoints):
            raise ValueError("waypoints: need at least one [x, y] point")
        if not np.all(np.isfinite(self.waypoints)):
            raise ValueError("waypoints: must be finite")
        self.robot = robot or RobotParams()
        self.speed, self.tolerance, self.turn_in_place, self.gain = speed, tolerance, turn_in_place, gain
        self.lookahead, self.corner, self.align_tolerance = lookahead, corner, align_tolerance
        self.control_period = control_period
        w = self.waypoints
        # stop[i]: the robot must stand still at waypoint i (a sharp corner or the end)
        self.stop = np.ones(len(w), bool)
        for i in range(1, len(w) - 1):
            a, b = w[i] - w[i - 1], w[i + 1] - w[i]
            if np.linalg.norm(a) > 1e-9 and np.linalg.norm(b) > 1e-9:
                turn = abs(math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b)))
                self.stop[i] = turn > corner
        self.index = 0
        self._leg_start: np.ndarray | None = None
        self._aligning = True

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints)

    def _advance(self, p: np.ndarray) -> None:
        while not self.done:
            g = self.waypoints[self.index]
            a = self._leg_start
            d = float(np.linalg.norm(g - p))
            ab = g - a
            t = float((p - a) @ ab / max(ab @ ab, 1e-12))
            if d < self.tolerance or (t >= 1.0 and d < 2 * self.tolerance) or (t >= 1.0 and not self.stop[self.index]):
                if self.stop[self.index]:
                    self._aligning = True
                self._leg_start = g.copy()
                self.index += 1
            else:
                break

    def __call__(self, obs, info) -> np.ndarray:
        x, y, th = (float(v) for v in info["pose"])
        p = np.array([x, y])
        if self._leg_start is None:
            self._leg_start = p.copy()
        self._advance(p)
        if self.done:
            return np.zeros(2, np.float32)
        rp = self.robot
        g = self.waypoints[self.index]
        a = self._leg_start
        ab = g - a
        length = float(np.linalg.norm(ab))
        u = ab / length if length > 1e-9 else np.zeros(2)
        along = float((p - a) @ u)
        to_end = length - along
        if to_end > self.lookahead and length > 1e-9:
            target = a + (along + self.lookahead) * u       # pure pursuit on the leg's line
        else:
            target = g
        err = heading_error((x, y, th), target)
        # yaw rate: proportional near zero, capped so that braking at max_yaw_accel ends at err = 0
        w = yaw_rate(err, self.gain, 0.6 * rp.max_yaw_rate, yaw_accel=0.7 * rp.max_yaw_accel)
        if self._aligning and abs(err) < self.align_tolerance:
            self._aligning = False
        elif abs(err) > self.turn_in_place:
            self._aligning = True
        if self._aligning:
            return np.array([0.0, w / rp.max_yaw_rate], np.float32)
        # distance to the next waypoint where the robot must stand still
        d_stop = float(np.linalg.norm(g - p))
        j = self.index
        while not self.stop[j]:
            d_stop += float(np.linalg.norm(self.waypoints[j + 1] - self.waypoints[j]))
            j += 1
        v = forward_speed(err, self.speed * rp.max_speed, 0.8 * rp.max_accel, d_stop - 0.5 * self.tolerance,
                          self.turn_in_place, min_speed=0.05)
        return np.array([v / rp.max_speed, w / rp.max_yaw_rate], np.float32)
