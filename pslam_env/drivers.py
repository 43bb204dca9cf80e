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
    """Keep a wall on ``side`` ("left" or "right") by steering into free space (the hand-on-wall rule).

    A beam direction is *passable* when no lidar point lies in the robot-wide strip (half width
    ``robot_radius + margin``) ahead along it for ``lookahead`` metres. With a wall within
    ``2·lookahead`` on the followed side, the robot heads for the passable direction closest to
    that side, so it hugs the wall, turns around corners and into wide doors, and turns away in
    dead ends; with no wall near, it takes the passable direction closest to straight ahead. With
    nothing passable it turns on the spot. Speed drops near obstacles ahead.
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
        if not passable.any():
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
