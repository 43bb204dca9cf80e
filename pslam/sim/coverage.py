"""Ground-truth coverage: which floor cells the true lidar footprint has swept so far.

The footprint of a scan is the polygon through the sensor position and the true beam end points
(hit point, or ``range_max`` along the beam when nothing is hit), filled with OpenCV. Only
non-wall cells inside the world's raster count as floor. This is privileged information: the
base environment's reward (newly observed floor area, m²) is computed from it.
"""
from __future__ import annotations

import cv2
import numba
import numpy as np

from pslam.core.geometry import GridSpec, Pose2D


class CoverageMap:
    """Boolean "seen" raster over ``floor`` (True = floor cell) on grid ``spec``."""

    _SHIFT = 4

    def __init__(self, floor: np.ndarray, spec: GridSpec):
        self.floor = np.ascontiguousarray(floor, dtype=bool)
        self.spec = spec
        self.seen = np.zeros(spec.shape, bool)
        self.floor_area = float(self.floor.sum()) * spec.cell_area
        self._n_seen = 0                   # = count_nonzero(seen), kept by update()

    def reset(self) -> None:
        """Forget everything seen."""
        self.seen[:] = False
        self._n_seen = 0

    @property
    def seen_area(self) -> float:
        """Floor area seen so far, m²."""
        return float(self._n_seen) * self.spec.cell_area

    def update(self, pose_world: Pose2D, angles_sensor: np.ndarray, true_ranges: np.ndarray,
               range_max: float) -> float:
        """Mark the footprint of one scan; returns the newly seen floor area (m²).

        ``angles_sensor`` are beam angles (rad) CCW from the heading, ``true_ranges`` the
        noiseless ranges (m, ``inf`` for no hit).
        """
        h, w = self.spec.shape
        poly, box = _footprint_pixels(pose_world.x, pose_world.y, pose_world.theta,
                                      np.asarray(angles_sensor, np.float64), np.asarray(true_ranges, np.float64),
                                      range_max, self.spec.origin_x, self.spec.origin_y,
                                      self.spec.resolution, w, h, self._SHIFT)
        c0, r0, c1, r1 = box
        if c1 <= c0 or r1 <= r0:
            return 0.0
        mask = np.zeros((r1 - r0, c1 - c0), np.uint8)
        cv2.fillPoly(mask, [poly], 1, lineType=cv2.LINE_8, shift=self._SHIFT)
        n = _merge_seen(mask, self.floor, self.seen, r0, c0)
        self._n_seen += n
        return n * self.spec.cell_area


@numba.njit(cache=True)
def _footprint_pixels(x, y, theta, angles, ranges, range_max, ox, oy, res, w, h, shift):
    """Footprint polygon in fixed-point pixel coordinates relative to its clipped bounding box
    ``(c0, r0, c1, r1)`` (cell centres at integer pixel coordinates)."""
    n = angles.shape[0]
    px = np.empty((n + 1, 2))
    px[0, 0] = (x - ox) / res - 0.5
    px[0, 1] = (y - oy) / res - 0.5
    for i in range(n):
        r = min(ranges[i], range_max)
        a = theta + angles[i]
        px[i + 1, 0] = (x + r * np.cos(a) - ox) / res - 0.5
        px[i + 1, 1] = (y + r * np.sin(a) - oy) / res - 0.5
    cmin, rmin = px[:, 0].min(), px[:, 1].min()
    cmax, rmax = px[:, 0].max(), px[:, 1].max()
    c0 = max(int(np.floor(cmin)), 0)
    r0 = max(int(np.floor(rmin)), 0)
    c1 = min(int(np.ceil(cmax)) + 1, w)
    r1 = min(int(np.ceil(rmax)) + 1, h)
    scale = float(1 << shift)
    lim = float(1 << 20)
    poly = np.empty((n + 1, 2), np.int32)
    for i in range(n + 1):
        poly[i, 0] = int(round(min(max((px[i, 0] - c0) * scale, -lim), lim)))
        poly[i, 1] = int(round(min(max((px[i, 1] - r0) * scale, -lim), lim)))
    return poly, (c0, r0, c1, r1)


@numba.njit(cache=True)
def _merge_seen(mask, floor, seen, r0, c0):
    """``seen |= mask & floor`` on the window at ``(r0, c0)``; returns the number of new cells."""
    n = 0
    for i in range(mask.shape[0]):
        for j in range(mask.shape[1]):
            if mask[i, j] and floor[r0 + i, c0 + j] and not seen[r0 + i, c0 + j]:
                seen[r0 + i, c0 + j] = True
                n += 1
    return n
