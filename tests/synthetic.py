"""A tiny synthetic 2-D world (line segments) with an exact, vectorised lidar ray caster.

Used by tests and by benchmarks to check the agent against known geometry without the simulator.
"""
from __future__ import annotations

import cv2
import numpy as np

from pslam.core.geometry import GridSpec, wrap_angle


class SegmentWorld:
    """Walls as segments ``(S, 4)`` = ``x0 y0 x1 y1`` (metres)."""

    def __init__(self, segments):
        self.seg = np.asarray(segments, np.float64).reshape(-1, 4)

    @classmethod
    def box_rooms(cls) -> SegmentWorld:
        """A 12 m x 8 m hall split by a wall with a door, plus a few boxes and a pillar: enough
        structure for scan matching along a loop."""
        segs = []

        def rect(x0, y0, x1, y1):
            segs.extend([(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)])

        rect(0, 0, 12, 8)
        segs.extend([(6, 0, 6, 3), (6, 4.2, 6, 8)])          # dividing wall with a door
        rect(2.0, 2.0, 2.6, 2.5)
        rect(9.0, 5.5, 9.8, 6.1)
        rect(3.5, 5.8, 4.1, 6.6)
        rect(8.2, 1.5, 8.6, 2.4)
        segs.extend([(0, 5.0, 1.0, 5.0), (11.0, 3.0, 12.0, 3.0), (4.5, 8.0, 4.5, 7.2)])
        return cls(segs)

    def raycast(self, pose, angles, max_range: float) -> np.ndarray:
        """Exact ranges (float64) from sensor ``pose`` along ``angles``; ``max_range`` if no hit."""
        x, y, th = (float(v) for v in pose)
        a = th + np.asarray(angles, np.float64)
        dx, dy = np.cos(a)[:, None], np.sin(a)[:, None]
        x0, y0, x1, y1 = (self.seg[:, k][None, :] for k in range(4))
        ex, ey = x1 - x0, y1 - y0
        den = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((x0 - x) * ey - (y0 - y) * ex) / den
            u = ((x0 - x) * dy - (y0 - y) * dx) / den
        ok = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
        t = np.where(ok, t, np.inf)
        r = t.min(axis=1)
        return np.where(np.isfinite(r) & (r < max_range), r, max_range)

    def occupancy_raster(self, resolution: float, margin: float = 0.5) -> tuple[np.ndarray, GridSpec]:
        """Cells a wall passes through (sampled at a quarter cell), and their grid."""
        xs = np.r_[self.seg[:, 0], self.seg[:, 2]]
        ys = np.r_[self.seg[:, 1], self.seg[:, 3]]
        spec = GridSpec.covering(xs.min(), ys.min(), xs.max(), ys.max(), resolution, margin)
        out = np.zeros(spec.shape, bool)
        for x0, y0, x1, y1 in self.seg:
            n = int(np.ceil(np.hypot(x1 - x0, y1 - y0) / (resolution / 4))) + 1
            t = np.linspace(0, 1, n)
            rc = spec.world_to_cell(np.stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)], 1))
            rc = rc[spec.contains(rc)]
            out[rc[:, 0], rc[:, 1]] = True
        return out, spec


def loop_route(n_steps: int = 400, speed: float = 0.05) -> np.ndarray:
    """True poses ``(n_steps, 3)`` along a smooth loop through both rooms of :meth:`box_rooms`."""
    way = np.array([[1.5, 1.2], [5.0, 1.2], [5.5, 3.6], [7.5, 3.6], [10.8, 1.2], [10.8, 6.8],
                    [7.0, 7.0], [6.5, 3.6], [5.0, 3.6], [1.2, 6.8], [1.2, 3.5], [1.5, 1.2]])
    seg = np.diff(way, axis=0)
    L = np.hypot(seg[:, 0], seg[:, 1])
    s = np.linspace(0, L.sum(), n_steps)
    cum = np.r_[0, np.cumsum(L)]
    i = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    f = (s - cum[i]) / L[i]
    xy = way[i] + f[:, None] * seg[i]
    # smooth corners
    k = 15
    pad = np.r_[xy[-k:], xy, xy[:k]]
    ker = np.ones(2 * k + 1) / (2 * k + 1)
    xy = np.stack([np.convolve(pad[:, 0], ker, "valid"), np.convolve(pad[:, 1], ker, "valid")], 1)
    d = np.gradient(xy, axis=0)
    th = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return np.column_stack([xy, wrap_angle(th)])


def hall_world(side: float):
    """The office inside an empty square hall ``side`` metres wide (bounds ``[-1, -1, side, side]``):
    a world whose size grows while the part the robot sees stays the same (step cost vs map size)."""
    from pslam.sim.world.loading import load_world
    from pslam.sim.world.world import Wall, World

    office = load_world("office")
    hall = Wall(np.array([[-0.5, -0.5], [side - 0.5, -0.5], [side - 0.5, side - 0.5], [-0.5, side - 0.5]]),
                closed=True)
    return World(f"hall{side:g}", (-1.0, -1.0, float(side), float(side)), [*office.walls, hall],
                 dict(office.poses), description=f"office in a {side:g} m hall")


# --- prediction rasters (0.1 m cells): walls drawn, what a robot at viewpoints sees, rooms along a corridor
PRED_RES = 0.1


def wall_raster(walls, shape):
    img = np.zeros(shape, np.uint8)
    for (ax, ay), (bx, by) in walls:       # metres -> cells (x = col, y = row)
        cv2.line(img, (int(round(ax / PRED_RES * 16)), int(round(ay / PRED_RES * 16))),
                 (int(round(bx / PRED_RES * 16)), int(round(by / PRED_RES * 16))), 1, 1, cv2.LINE_8, shift=4)
    return img.astype(bool)


def visible_cells(occ, viewpoints, max_range=15.0, n_rays=1440):
    """Cells seen from the viewpoints (metres): free up to and including the first occupied cell."""
    H, W = occ.shape
    seen = np.zeros(occ.shape, bool)
    # rays stop at 4-connected walls (a ray cannot slip between the diagonal cells of a slanted wall)
    block = cv2.dilate(occ.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))).astype(bool)
    steps = np.arange(0, max_range / PRED_RES, 0.25)
    ang = np.linspace(0, 2 * np.pi, n_rays, endpoint=False)
    for vx, vy in viewpoints:
        x = vx / PRED_RES + np.cos(ang)[:, None] * steps[None]
        y = vy / PRED_RES + np.sin(ang)[:, None] * steps[None]
        c = np.clip(np.floor(x + 0.5).astype(int), 0, W - 1)
        r = np.clip(np.floor(y + 0.5).astype(int), 0, H - 1)
        hit = block[r, c]
        first = np.where(hit.any(1), hit.argmax(1), len(steps) - 1)
        keep = np.arange(len(steps))[None, :] <= first[:, None]
        seen[r[keep], c[keep]] = True
    # the wall cells next to seen floor are seen too
    near = cv2.dilate(seen.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    return seen | (near & occ)


def room_row(widths, depth=5.0, y0=2.0, corridor=2.0, door=(0.4, 1.3)):
    """South rooms of the given widths along a corridor (metres); door near each room's west end."""
    walls = []
    x = 1.0
    y1 = y0 + depth
    for w in widths:
        walls += [((x, y0), (x + w, y0)), ((x, y0), (x, y1)), ((x + w, y0), (x + w, y1)),
                  ((x, y1), (x + door[0], y1)), ((x + door[1], y1), (x + w, y1))]
        x += w
    walls += [((1.0, y1 + corridor), (x, y1 + corridor)), ((1.0, y1), (1.0, y1 + corridor)),
              ((x, y1), (x, y1 + corridor))]
    return walls, x
