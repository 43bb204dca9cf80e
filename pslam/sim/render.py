"""Top-down rendering of a world, the robot, its lidar and its trajectory (OpenCV, RGB uint8).

Images have north up: world y grows toward the top of the picture.
"""
from __future__ import annotations

import cv2
import numpy as np

from pslam.core.geometry import Pose2D
from pslam.sim.world.world import World

BACKGROUND = (255, 255, 255)
ROBOT_COLOR = (30, 90, 200)
RAY_COLOR = (255, 170, 60)
HIT_COLOR = (220, 40, 40)
TRAJECTORY_COLOR = (40, 160, 60)


class TopDownRenderer:
    """Draws frames of a world at ``pixels_per_metre``. The walls are drawn once per world."""

    _SHIFT = 4

    def __init__(self, world: World, pixels_per_metre: float = 30.0, max_pixels: int = 1200):
        xmin, ymin, xmax, ymax = world.bounds
        ppm = min(pixels_per_metre, max_pixels / max(xmax - xmin, ymax - ymin))
        self.ppm = float(ppm)
        self.xmin, self.ymax = xmin, ymax
        self.size = (int(np.ceil((ymax - ymin) * ppm)), int(np.ceil((xmax - xmin) * ppm)))
        self.background = np.full(self.size + (3,), BACKGROUND, np.uint8)
        width = max(1, int(round(0.06 * self.ppm)))
        for wall in world.walls:          # solid obstacles and their holes, in file order
            if wall.filled or wall.hole:
                fill = tuple(int(c) for c in (wall.color if wall.filled else BACKGROUND))
                cv2.fillPoly(self.background, [self._px(wall.points)], fill, cv2.LINE_AA, shift=self._SHIFT)
        for wall in world.walls:
            cv2.polylines(self.background, [self._px(wall.points)], wall.closed or wall.filled or wall.hole,
                          tuple(int(c) for c in wall.color), width, cv2.LINE_AA, shift=self._SHIFT)

    def _px(self, xy: np.ndarray) -> np.ndarray:
        """World metres ``(N, 2)`` → fixed-point pixel coordinates for OpenCV (int32)."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        u = (xy[:, 0] - self.xmin) * self.ppm
        v = (self.ymax - xy[:, 1]) * self.ppm
        return np.round(np.stack([u, v], -1) * (1 << self._SHIFT)).clip(-(1 << 24), 1 << 24).astype(np.int32)

    def draw(self, pose_world: Pose2D, robot_radius: float, trajectory: np.ndarray | None = None,
             hits_world: np.ndarray | None = None, ray_stride: int = 4) -> np.ndarray:
        """A frame: walls, trajectory ``(T, 2)``, lidar rays to ``hits_world`` ``(N, 2)`` (every
        ``ray_stride``-th ray drawn, all hit points dotted), the robot and its heading."""
        img = self.background.copy()
        if trajectory is not None and len(trajectory) > 1:
            cv2.polylines(img, [self._px(trajectory)], False, TRAJECTORY_COLOR, 2, cv2.LINE_AA, self._SHIFT)
        centre = self._px([[pose_world.x, pose_world.y]])[0]
        if hits_world is not None and len(hits_world):
            ends = self._px(hits_world)
            rays = np.stack([np.broadcast_to(centre, ends.shape), ends], axis=1)[::max(1, ray_stride)]
            cv2.polylines(img, list(rays), False, RAY_COLOR, 1, cv2.LINE_AA, self._SHIFT)
            h, w = img.shape[:2]
            uv = ends >> self._SHIFT
            uv = uv[(uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)]
            dot = max(1, int(round(0.03 * self.ppm)))
            for du in range(-dot + 1, dot):
                for dv in range(-dot + 1, dot):
                    img[np.clip(uv[:, 1] + dv, 0, h - 1), np.clip(uv[:, 0] + du, 0, w - 1)] = HIT_COLOR
        r = int(round(robot_radius * self.ppm * (1 << self._SHIFT)))
        cv2.circle(img, tuple(centre), r, ROBOT_COLOR, 2, cv2.LINE_AA, self._SHIFT)
        nose = self._px([[pose_world.x + robot_radius * np.cos(pose_world.theta),
                          pose_world.y + robot_radius * np.sin(pose_world.theta)]])[0]
        cv2.line(img, tuple(centre), tuple(nose), ROBOT_COLOR, 2, cv2.LINE_AA, self._SHIFT)
        return img
