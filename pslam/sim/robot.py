"""Differential-drive robot (Pioneer 3-DX defaults) as a pymunk body in a world of static walls.

Defaults come from the Pioneer 3-DX published specification and ARIA's ``p3dx.p`` parameter
file: wheel diameter 195 mm, wheel separation 0.33 m, swing radius 0.267 m (the collision
circle), mass 9 kg, top speed 1.2 m/s, top rotation 300 °/s, ARIA's default accelerations
0.3 m/s² and 100 °/s², 500-line quadrature encoders (×4) behind a 38.3:1 gearbox
(76,600 ticks per wheel revolution).

Drive model (per physics substep of length dt):

1. The commanded body velocity (v, ω) moves toward the target by at most the acceleration
   limits; wheel surface speeds are ``v_l = v - ω·b/2``, ``v_r = v + ω·b/2`` (b = track width),
   saturated at ``max_wheel_speed`` keeping the curvature.
2. The wheels turn at those speeds whatever the body does: their travel drives the encoders.
3. The body is given the velocity the wheels would produce (heading-aligned, no lateral slip;
   midpoint heading so that free motion follows the exact arc); pymunk detects contacts and the
   body is projected back out of any wall it entered (see ``_depenetrate``).
   Against a wall the body stops while the wheels keep turning: that is wheel **slip**, and the
   encoders over-count exactly as on a real robot.

The body's moment of inertia is infinite, so contacts never spin it: heading follows ω.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from pslam.core.geometry import Pose2D

WALL_COLLISION_TYPE = 1
ROBOT_COLLISION_TYPE = 2


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters (SI units). Defaults: Pioneer 3-DX."""

    radius: float = 0.267            #: collision circle (swing radius), m
    wheel_radius: float = 0.0975     #: m (195 mm wheels)
    track_width: float = 0.33        #: distance between the wheels' contact points, m
    mass: float = 9.0                #: kg
    max_speed: float = 1.2           #: m/s, |v| limit
    max_yaw_rate: float = math.radians(300.0)   #: rad/s, |ω| limit
    max_wheel_speed: float = 1.2     #: m/s, each wheel's surface speed limit
    max_accel: float = 0.3           #: m/s²
    max_yaw_accel: float = math.radians(100.0)  #: rad/s²
    ticks_per_rev: int = 76_600      #: encoder ticks per wheel revolution

    def __post_init__(self):
        for name in ("radius", "wheel_radius", "track_width", "mass", "max_speed", "max_yaw_rate",
                     "max_wheel_speed", "max_accel", "max_yaw_accel"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"robot.{name}: must be a positive number, got {v!r}")
        if not (isinstance(self.ticks_per_rev, (int, np.integer)) and self.ticks_per_rev > 0):
            raise ValueError(f"robot.ticks_per_rev: must be a positive integer, got {self.ticks_per_rev!r}")

    @property
    def metres_per_tick(self) -> float:
        """Wheel surface travel per encoder tick (m)."""
        return 2.0 * math.pi * self.wheel_radius / self.ticks_per_rev


def build_space(segments: np.ndarray, wall_radius: float = 0.02) -> pymunk.Space:
    """A pymunk space (no gravity, top-down) holding the walls as static segments."""
    space = pymunk.Space()
    space.gravity = (0.0, 0.0)
    space.collision_slop = 0.001       # metres: allow ≤ 1 mm overlap (pymunk's default is 0.1)
    space.iterations = 10
    body = space.static_body
    shapes = []
    for x1, y1, x2, y2 in np.asarray(segments, float):
        s = pymunk.Segment(body, (x1, y1), (x2, y2), wall_radius)
        s.friction = 0.3
        s.elasticity = 0.0
        s.collision_type = WALL_COLLISION_TYPE
        shapes.append(s)
    space.add(*shapes)
    return space


class DiffDriveRobot:
    """The robot body in a pymunk space, driven by target wheel or body velocities.

    Frames: pose in the world frame; ``(v, ω)`` in the robot frame (v forward, m/s; ω CCW, rad/s).
    """

    def __init__(self, space: pymunk.Space, params: RobotParams, pose_world: Pose2D):
        self.space = space
        self.params = params
        self.body = pymunk.Body(params.mass, float("inf"))
        self.shape = pymunk.Circle(self.body, params.radius)
        self.shape.friction = 0.3
        self.shape.elasticity = 0.0
        self.shape.collision_type = ROBOT_COLLISION_TYPE
        space.add(self.body, self.shape)
        self._contact = False
        space.on_collision(ROBOT_COLLISION_TYPE, WALL_COLLISION_TYPE, pre_solve=self._on_contact)
        self.reset(pose_world)

    def _on_contact(self, arbiter, space, data) -> None:
        self._contact = True

    def _depenetrate(self, arbiter) -> None:
        """Project the body out of a wall it moved into during the last substep.

        pymunk integrates positions before it solves contacts, and the drive sets the body's
        velocity every substep, so without this the robot would sink into walls by up to
        v·dt. Moving it back along the contact normal keeps walls hard (≤ 1 mm overlap) and
        leaves the tangential part of the motion: the robot scrapes along a wall it hits at
        an angle, while its wheels keep turning (slip).
        """
        cps = arbiter.contact_point_set
        depth = max((-p.distance for p in cps.points), default=0.0)
        if depth <= 0.0:
            return
        sign = -1.0 if arbiter.shapes[0] is self.shape else 1.0
        n = cps.normal
        x, y = self.body.position
        self.body.position = (x + sign * depth * n.x, y + sign * depth * n.y)

    def reset(self, pose_world: Pose2D) -> None:
        """Place the robot at rest at ``pose_world``."""
        self.body.position = (pose_world.x, pose_world.y)
        self.body.angle = pose_world.theta
        self.body.velocity = (0.0, 0.0)
        self.body.angular_velocity = 0.0
        self.v = 0.0          # commanded (accel-limited) body speed, m/s
        self.w = 0.0          # commanded yaw rate, rad/s
        self.space.reindex_shapes_for_body(self.body)

    @property
    def pose(self) -> Pose2D:
        """True pose in the world frame."""
        x, y = self.body.position
        return Pose2D(x, y, self.body.angle)

    def wheel_speeds_to_twist(self, v_left: float, v_right: float) -> tuple[float, float]:
        """Wheel surface speeds (m/s) → body (v m/s, ω rad/s)."""
        return 0.5 * (v_left + v_right), (v_right - v_left) / self.params.track_width

    def _saturate(self, v: float, w: float) -> tuple[float, float]:
        p = self.params
        v = min(max(v, -p.max_speed), p.max_speed)
        w = min(max(w, -p.max_yaw_rate), p.max_yaw_rate)
        half = 0.5 * w * p.track_width
        peak = max(abs(v - half), abs(v + half))
        if peak > p.max_wheel_speed:          # keep the curvature, slow both wheels
            k = p.max_wheel_speed / peak
            v, w = v * k, w * k
        return v, w

    def drive(self, v_target: float, w_target: float, dt: float, substeps: int):
        """Advance the physics by ``substeps`` substeps of ``dt`` seconds toward the target twist.

        Returns ``(travel_lr, yaw_rates, contact)``: wheel surface travel ``[left, right]`` in
        metres over the whole interval (what the encoders see, slip included), the body's true
        yaw rate (rad/s) in each substep ``(substeps,)``, and whether the body touched a wall.
        """
        p = self.params
        v_target, w_target = self._saturate(v_target, w_target)
        dv, dw = p.max_accel * dt, p.max_yaw_accel * dt
        half_track = 0.5 * p.track_width
        body, step = self.body, self.space.step
        v, w = self.v, self.w
        travel_l = travel_r = 0.0
        rates = np.empty(substeps)
        self._contact = False
        for k in range(substeps):
            v += min(max(v_target - v, -dv), dv)
            w += min(max(w_target - w, -dw), dw)
            theta0 = body.angle
            heading = theta0 + 0.5 * w * dt
            body.velocity = (v * math.cos(heading), v * math.sin(heading))
            body.angular_velocity = w
            step(dt)
            if self._contact:
                body.each_arbiter(self._depenetrate)
            rates[k] = (body.angle - theta0) / dt
            travel_l += (v - w * half_track) * dt
            travel_r += (v + w * half_track) * dt
        self.v, self.w = v, w
        return np.array([travel_l, travel_r]), rates, self._contact
