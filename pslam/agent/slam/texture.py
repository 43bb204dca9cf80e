"""Texture map: the lidar's per-beam colour projected into an RGB raster beside the occupancy grid.

Texture mapping usually projects camera colours into the map with the best particle's pose; our
simulator gives a uint8 RGB colour per lidar beam instead, so each beam's colour is added at its
endpoint cell (beams with a return only), using the pose of the best particle at that time. Each
cell keeps the running mean of the colours it received. The raster follows the grid's :class:`GridSpec` and
grows with it.
"""
from __future__ import annotations

import numpy as np

from pslam.core.geometry import GridSpec


class TextureMap:
    """Running-mean RGB per cell on a growing grid (float32 sums + uint32 counts)."""

    def __init__(self, spec: GridSpec | None = None):
        self.spec = spec
        self.sum = None if spec is None else np.zeros(spec.shape + (3,), np.float32)
        self.count = None if spec is None else np.zeros(spec.shape, np.uint32)

    def fit(self, spec: GridSpec) -> None:
        """Re-grid to ``spec`` (same resolution, cell-aligned, containing the old extent)."""
        if self.spec == spec:
            return
        new_sum = np.zeros(spec.shape + (3,), np.float32)
        new_count = np.zeros(spec.shape, np.uint32)
        if self.spec is not None:
            c0 = int(round((self.spec.origin_x - spec.origin_x) / spec.resolution))
            r0 = int(round((self.spec.origin_y - spec.origin_y) / spec.resolution))
            h, w = self.spec.shape
            rs, cs = max(r0, 0), max(c0, 0)
            re, ce = min(r0 + h, spec.height), min(c0 + w, spec.width)
            if re > rs and ce > cs:
                new_sum[rs:re, cs:ce] = self.sum[rs - r0:re - r0, cs - c0:ce - c0]
                new_count[rs:re, cs:ce] = self.count[rs - r0:re - r0, cs - c0:ce - c0]
        self.spec, self.sum, self.count = spec, new_sum, new_count

    def add_scan(self, spec: GridSpec, pose, ranges, angles, colors, max_range: float,
                 min_range: float = 0.05) -> None:
        """Add one scan's colours (``colors`` uint8 ``(N, 3)``) seen from ``pose``."""
        self.fit(spec)
        r = np.asarray(ranges, np.float64)
        a = np.asarray(angles, np.float64)
        ok = (r >= min_range) & (r < max_range) & np.isfinite(r)
        if not ok.any():
            return
        x, y, th = (float(v) for v in pose)
        xy = np.stack([x + r[ok] * np.cos(th + a[ok]), y + r[ok] * np.sin(th + a[ok])], 1)
        rc = spec.world_to_cell(xy)
        inside = spec.contains(rc)
        rc = rc[inside]
        col = np.asarray(colors, np.float32)[ok][inside]
        flat = rc[:, 0] * spec.width + rc[:, 1]
        s = self.sum.reshape(-1, 3)
        for ch in range(3):
            np.add.at(s[:, ch], flat, col[:, ch])
        np.add.at(self.count.reshape(-1), flat, 1)

    def image(self, background=(205, 205, 205)) -> np.ndarray:
        """uint8 RGB ``(H, W, 3)`` in GridSpec order (row 0 = lowest y); unseen cells get ``background``."""
        if self.spec is None:
            return np.zeros((0, 0, 3), np.uint8)
        out = np.empty(self.sum.shape, np.uint8)
        out[:] = np.asarray(background, np.uint8)
        seen = self.count > 0
        out[seen] = np.clip(self.sum[seen] / self.count[seen, None] + 0.5, 0, 255).astype(np.uint8)
        return out

    @property
    def has_data(self) -> bool:
        return self.count is not None and bool(self.count.any())
