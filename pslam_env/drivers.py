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

from pslam_env.geometry import wrap_angle


def _sector_min(ranges: np.ndarray, angles: np.ndarray, lo: float, hi: float, default: float) -> float:
    """Smallest valid range (m) among beams with angle in [lo, hi] rad (0.0 readings are invalid)."""
    sel = (angles >= lo) & (angles <= hi) & (ranges > 0)
    return float(ranges[sel].min()) if sel.any() else default


class WallFollower:
    """Follow the wall on ``side`` ("left" or "right") at ``distance`` metres.

    Proportional control of the side distance (minimum range in the 20°–110° sector on that
    side); a front check turns on the spot when something is closer than ``front_stop``; when
    the wall ends (a door, a corner) the robot curves around it, and in open space it drives
    straight until it meets a wall.
    """

    def __init__(self, angles: np.ndarray, side: str = "right", distance: float = 0.8,
                 speed: float = 0.6, front_stop: float = 1.2, gain: float = 1.0):
        if side not in ("left", "right"):
            raise ValueError(f"side: expected 'left' or 'right', got {side!r}")
        self.angles = np.asarray(angles, float)
        self.sign = 1.0 if side == "left" else -1.0
        self.distance, self.speed, self.front_stop, self.gain = distance, speed, front_stop, gain
        self._since_wall = 10 ** 6      # steps since a wall was last followed

    def __call__(self, obs, info=None) -> np.ndarray:
        r = np.asarray(obs["lidar_ranges"], float)
        front = _sector_min(r, self.angles, -0.4, 0.4, np.inf)
        lo, hi = (0.35, 1.9) if self.sign > 0 else (-1.9, -0.35)
        side = _sector_min(r, self.angles, lo, hi, np.inf)
        if front < self.front_stop:                      # wall ahead: turn on the spot, away from the side
            return np.array([0.0, -self.sign * 0.4], np.float32)
        if side < 2.5 * self.distance:                   # follow: proportional on the side distance
            self._since_wall = 0
            turn = float(np.clip(self.gain * (side - self.distance), -0.3, 0.3)) * self.sign
            return np.array([self.speed, turn], np.float32)
        self._since_wall += 1
        if self._since_wall < 40:                        # wall ended (door, corner): curve around it
            return np.array([0.5 * self.speed, self.sign * 0.2], np.float32)
        return np.array([self.speed, 0.0], np.float32)   # open space: go straight until a wall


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
    """Visit ``waypoints`` ``(W, 2)`` (world metres) in order using ``info["pose"]``.

    Turns on the spot when the bearing error exceeds ``turn_in_place`` rad, otherwise drives at
    ``speed`` with proportional heading control. ``done`` becomes True after the last waypoint.
    """

    def __init__(self, waypoints, speed: float = 0.5, tolerance: float = 0.3,
                 turn_in_place: float = 0.6, gain: float = 1.2):
        self.waypoints = np.asarray(waypoints, float).reshape(-1, 2)
        if not len(self.waypoints):
            raise ValueError("waypoints: need at least one [x, y] point")
        self.speed, self.tolerance, self.turn_in_place, self.gain = speed, tolerance, turn_in_place, gain
        self.index = 0

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints)

    def __call__(self, obs, info) -> np.ndarray:
        x, y, th = info["pose"]
        while not self.done and math.hypot(*(self.waypoints[self.index] - (x, y))) < self.tolerance:
            self.index += 1
        if self.done:
            return np.zeros(2, np.float32)
        gx, gy = self.waypoints[self.index]
        err = float(wrap_angle(math.atan2(gy - y, gx - x) - th))
        turn = float(np.clip(self.gain * err, -0.6, 0.6))
        if abs(err) > self.turn_in_place:
            return np.array([0.0, turn], np.float32)
        return np.array([self.speed * (1.0 - 0.5 * abs(err) / self.turn_in_place), turn], np.float32)
