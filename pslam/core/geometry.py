"""Planar geometry shared by the simulator and the agent.

Conventions (used everywhere in pslam):

* Lengths in metres, angles in radians, time in seconds.
* The world frame is right-handed with x east, y north, z up; headings are measured
  counter-clockwise from the world x axis and wrapped to [-pi, pi).
* The robot frame has x forward and y to the left; sensor angles are counter-clockwise
  from the robot's heading (as in CARMEN and ROS).
* A :class:`Pose2D` named ``pose_world`` maps points from the robot frame into the world
  frame: ``points_world = pose_world.transform(points_robot)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def wrap_angle(angle):
    """Wrap an angle or an array of angles (radians) to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def relative_pose(pose_i: np.ndarray, pose_j: np.ndarray) -> np.ndarray:
    """``pose_i^-1 ⊕ pose_j`` for arrays ``(..., 3)`` of ``(x, y, theta)`` (m, rad): ``pose_j`` in
    ``pose_i``'s frame (the batch form of :meth:`Pose2D.relative_to`)."""
    pi, pj = np.asarray(pose_i, float), np.asarray(pose_j, float)
    c, s = np.cos(pi[..., 2]), np.sin(pi[..., 2])
    dx, dy = pj[..., 0] - pi[..., 0], pj[..., 1] - pi[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(pj[..., 2] - pi[..., 2])], axis=-1)


def compose(pose_a: np.ndarray, rel_b: np.ndarray) -> np.ndarray:
    """``pose_a ⊕ rel_b`` for arrays ``(..., 3)`` (the batch form of :meth:`Pose2D.compose`)."""
    a, b = np.asarray(pose_a, float), np.asarray(rel_b, float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([a[..., 0] + c * b[..., 0] - s * b[..., 1], a[..., 1] + s * b[..., 0] + c * b[..., 1],
                     wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


@dataclass(frozen=True)
class Pose2D:
    """A rigid planar pose: position (x, y) in metres and heading theta in radians.

    ``a.compose(b)`` is the pose ``b`` expressed in ``a``'s frame, carried into ``a``'s parent
    frame (SE(2) product a ⊕ b); ``a.inverse()`` is a⁻¹, so ``a.inverse().compose(b)`` is the
    relative motion from ``a`` to ``b`` (b ⊖ a).
    """

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "x", float(self.x))
        object.__setattr__(self, "y", float(self.y))
        object.__setattr__(self, "theta", float(wrap_angle(self.theta)))

    @classmethod
    def from_array(cls, a) -> Pose2D:
        """Build from a length-3 sequence ``(x, y, theta)``."""
        x, y, th = (float(v) for v in a)
        return cls(x, y, th)

    def as_array(self) -> np.ndarray:
        """``np.array([x, y, theta])`` (float64)."""
        return np.array([self.x, self.y, self.theta])

    def compose(self, other: Pose2D) -> Pose2D:
        """SE(2) product ``self ⊕ other``."""
        c, s = np.cos(self.theta), np.sin(self.theta)
        return Pose2D(self.x + c * other.x - s * other.y,
                      self.y + s * other.x + c * other.y,
                      self.theta + other.theta)

    def inverse(self) -> Pose2D:
        """SE(2) inverse, so that ``p.compose(p.inverse())`` is the identity."""
        c, s = np.cos(self.theta), np.sin(self.theta)
        return Pose2D(-c * self.x - s * self.y, s * self.x - c * self.y, -self.theta)

    def relative_to(self, base: Pose2D) -> Pose2D:
        """This pose expressed in ``base``'s frame (``base⁻¹ ⊕ self``)."""
        return base.inverse().compose(self)

    def transform(self, points) -> np.ndarray:
        """Map ``(N, 2)`` points from this pose's frame into the parent frame."""
        p = np.asarray(points, dtype=float)
        c, s = np.cos(self.theta), np.sin(self.theta)
        out = np.empty_like(p)
        out[..., 0] = self.x + c * p[..., 0] - s * p[..., 1]
        out[..., 1] = self.y + s * p[..., 0] + c * p[..., 1]
        return out

    def distance_to(self, other: Pose2D) -> float:
        """Euclidean distance between the two positions (metres)."""
        return float(np.hypot(self.x - other.x, self.y - other.y))

    def __repr__(self) -> str:
        return f"Pose2D(x={self.x:.3f}, y={self.y:.3f}, theta={self.theta:.4f})"


def point_segment_distance(points, seg_a, seg_b) -> np.ndarray:
    """Distances (metres) from ``(P, 2)`` points to ``(S, 2)``-``(S, 2)`` segments, shape ``(P, S)``."""
    p = np.asarray(points, float)[:, None, :]
    a = np.asarray(seg_a, float)[None, :, :]
    ab = np.asarray(seg_b, float)[None, :, :] - a
    denom = np.maximum((ab ** 2).sum(-1), 1e-18)
    t = np.clip(((p - a) * ab).sum(-1) / denom, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.linalg.norm(p - closest, axis=-1)


def segment_segment_distance(a1, a2, b1, b2) -> np.ndarray:
    """Distances (metres) between ``(P, 2)``-``(P, 2)`` segments and ``(S, 2)``-``(S, 2)`` segments, ``(P, S)``.

    Zero where two segments cross or touch; otherwise the smallest endpoint-to-segment distance.
    """
    a1, a2 = np.asarray(a1, float).reshape(-1, 2), np.asarray(a2, float).reshape(-1, 2)
    b1, b2 = np.asarray(b1, float).reshape(-1, 2), np.asarray(b2, float).reshape(-1, 2)
    d = np.minimum.reduce([point_segment_distance(a1, b1, b2), point_segment_distance(a2, b1, b2),
                           point_segment_distance(b1, a1, a2).T, point_segment_distance(b2, a1, a2).T])

    def cross(o, u, p):  # z of (u - o) x (p - o), broadcast (P, S)
        return (u[..., 0] - o[..., 0]) * (p[..., 1] - o[..., 1]) - (u[..., 1] - o[..., 1]) * (p[..., 0] - o[..., 0])
    A1, A2, B1, B2 = a1[:, None], a2[:, None], b1[None], b2[None]
    crosses = ((cross(B1, B2, A1) * cross(B1, B2, A2) < 0) & (cross(A1, A2, B1) * cross(A1, A2, B2) < 0))
    return np.where(crosses, 0.0, d)


@dataclass(frozen=True)
class GridSpec:
    """Geometry of a regular raster over the world plane.

    Cell ``(row, col)`` covers ``x ∈ [origin_x + col·resolution, origin_x + (col+1)·resolution)`` and
    ``y ∈ [origin_y + row·resolution, …)``: row 0 is the *lowest* y (as in a ROS ``map_server``
    map, whose ``origin`` is the lower-left corner). Arrays on this grid are indexed ``[row, col]``
    with shape ``(height, width)``; flip them vertically (``np.flipud``) to view them as an image.
    """

    resolution: float
    origin_x: float
    origin_y: float
    width: int
    height: int

    @classmethod
    def covering(cls, xmin: float, ymin: float, xmax: float, ymax: float,
                 resolution: float, margin: float = 0.0) -> GridSpec:
        """The smallest grid of ``resolution`` cells covering the box plus ``margin`` metres."""
        if not resolution > 0:
            raise ValueError(f"resolution must be > 0 m, got {resolution!r}")
        ox, oy = xmin - margin, ymin - margin
        w = int(np.ceil((xmax + margin - ox) / resolution - 1e-9))
        h = int(np.ceil((ymax + margin - oy) / resolution - 1e-9))
        return cls(float(resolution), float(ox), float(oy), max(w, 1), max(h, 1))

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)``, the numpy shape of arrays on this grid."""
        return (self.height, self.width)

    @property
    def cell_area(self) -> float:
        """Area of one cell in m²."""
        return self.resolution ** 2

    def world_to_cell(self, xy) -> np.ndarray:
        """Integer ``(row, col)`` indices (``(N, 2)``, int64) of world points ``(N, 2)``; may be out of range."""
        xy = np.asarray(xy, float)
        col = np.floor((xy[..., 0] - self.origin_x) / self.resolution).astype(np.int64)
        row = np.floor((xy[..., 1] - self.origin_y) / self.resolution).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def cell_to_world(self, rc) -> np.ndarray:
        """World coordinates ``(N, 2)`` of the centres of cells ``(row, col)``."""
        rc = np.asarray(rc, float)
        x = self.origin_x + (rc[..., 1] + 0.5) * self.resolution
        y = self.origin_y + (rc[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def world_to_pixel(self, xy) -> np.ndarray:
        """Continuous pixel coordinates ``(col, row)`` in which cell centres are integers (for OpenCV drawing)."""
        xy = np.asarray(xy, float)
        return np.stack([(xy[..., 0] - self.origin_x) / self.resolution - 0.5,
                         (xy[..., 1] - self.origin_y) / self.resolution - 0.5], axis=-1)

    def contains(self, rc) -> np.ndarray:
        """Boolean mask of ``(row, col)`` indices that fall inside the grid."""
        rc = np.asarray(rc)
        return (rc[..., 0] >= 0) & (rc[..., 0] < self.height) & (rc[..., 1] >= 0) & (rc[..., 1] < self.width)
