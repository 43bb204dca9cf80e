"""A planar scanning lidar (SICK LMS200-like) over the world's wall segments.

Frames and units
----------------
* Metres and radians throughout. Beam angles in a :class:`LidarConfig` / :class:`LidarScan`
  are in the **sensor frame**, which is the robot frame shifted forward by ``mount_x``: angle 0
  is the robot's heading and angles grow counter-clockwise (to the robot's left), the first beam
  at ``-fov/2`` (as in CARMEN logs: -90° … +90° for the LMS200's 180° field of view).
* :meth:`RayCaster.cast` takes **world-frame** origins and angles (CCW from the world x axis).
* Walls are infinitely thin: the centre lines of the world's wall pieces
  (:meth:`pslam.sim.world.world.World.segments`).

Range semantics of :meth:`Lidar.scan` (``ranges``, float32 metres)
-----------------------------------------------------------------
* **max-range reading** — no wall within ``range_max`` along the beam: reported as exactly
  ``float32(range_max)``. It means "free up to range_max, nothing seen": a mapper may clear the
  beam's cells but must not mark an obstacle. Its colour is (0, 0, 0).
* **dropout** — with probability ``dropout_prob`` per beam the sensor returns nothing usable:
  reported as ``0.0``. Any reading below ``range_min`` (``0.0`` included) is invalid and must be
  ignored; its colour is (0, 0, 0).
* **too close** — a hit whose noisy range is below ``range_min`` is reported as ``0.0`` (invalid).
* otherwise **a hit**: ``true_range + N(0, range_noise_std²)``, clipped to
  ``[range_min, range_max)`` (the upper clip stays strictly below ``range_max`` so that a hit is
  never mistaken for a max-range reading). ``colors`` holds the RGB of the wall piece hit.

So ``valid = (ranges >= range_min) & (ranges < range_max)`` selects the obstacle readings.
``true_ranges`` (float64) are the noiseless distances to the first wall, ``inf`` where none lies
within ``range_max``. ``rng=None`` scans noiselessly (no noise, no dropouts); otherwise all
randomness comes from the passed ``numpy.random.Generator``, and every scan draws exactly
``2 * num_beams`` samples from it (``num_beams`` normals, then ``num_beams`` uniforms) whatever the
outcome, so episodes replay deterministically from a seed.

Ray casting
-----------
:class:`RayCaster` is exact ray-vs-segment geometry accelerated by a uniform grid: every wall piece
is listed (CSR arrays) in each grid cell that it touches, cells slightly enlarged so that pieces
lying on cell borders are listed on both sides. Each ray walks the cells it crosses
(Amanatides–Woo DDA) in a ``numba`` kernel, tests the pieces listed there and stops as soon as the
nearest hit found so far lies before the exit of the current cell, when the walk passes
``max_range``, or when it leaves the grid (the grid covers every segment, so leaving it means no
hit). Degenerate cases are resolved deterministically:

* a piece is hit when the ray meets it with segment parameter ``u ∈ [-1e-9, 1 + 1e-9]``, so a ray
  through an endpoint shared by two pieces (a polyline vertex, a corner) always hits, never slips
  through the crack;
* equal distances are resolved by the lower segment index;
* a ray parallel to a piece does not hit it, unless exactly collinear with it, in which case it
  hits the piece's nearer endpoint (or at distance 0 when the origin lies on the piece);
* an origin exactly on a piece gives distance 0 for every beam that is not parallel to the piece.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pslam.core.geometry import Pose2D
from pslam.sim.ray_kernels import U_EPS, _build_grid, _cast_fan, _cast_fans, _scan_kernel

#: Largest number of grid cells the acceleration grid may have (the cell size grows to fit).
MAX_GRID_CELLS = 1 << 22


# ---------------------------------------------------------------------------------------- config
@dataclass(frozen=True)
class LidarConfig:
    """Scanner parameters; defaults are a SICK LMS200 as in the CARMEN data sets.

    Attributes:
        num_beams: number of beams per scan (181: 1° spacing over 180°).
        fov_deg: field of view in degrees, ``0 < fov_deg <= 360``.
        range_min: readings below this (metres) are invalid and reported as 0.
        range_max: beams that see no wall within this (metres) are reported as ``range_max``.
        range_noise_std: standard deviation (metres) of the additive Gaussian range noise.
        dropout_prob: probability that a beam returns nothing usable (reported as 0).
        mount_x: forward offset (metres) of the sensor from the robot's centre, robot frame.
    """

    num_beams: int = 181
    fov_deg: float = 180.0
    range_min: float = 0.1
    range_max: float = 80.0
    range_noise_std: float = 0.01
    dropout_prob: float = 0.002
    mount_x: float = 0.0

    def __post_init__(self):
        if isinstance(self.num_beams, bool) or int(self.num_beams) != self.num_beams or self.num_beams < 1:
            raise ValueError(f"num_beams must be an integer >= 1, got {self.num_beams!r}")
        object.__setattr__(self, "num_beams", int(self.num_beams))  # frozen: set once, here
        checks = [
            ("fov_deg", 0.0 < self.fov_deg <= 360.0, "must be in (0, 360] degrees"),
            ("range_min", math.isfinite(self.range_min) and self.range_min >= 0.0, "must be a finite value >= 0 m"),
            ("range_max", math.isfinite(self.range_max) and self.range_max > self.range_min,
             f"must be finite and > range_min ({self.range_min!r} m)"),
            ("range_noise_std", math.isfinite(self.range_noise_std) and self.range_noise_std >= 0.0,
             "must be a finite value >= 0 m"),
            ("dropout_prob", 0.0 <= self.dropout_prob <= 1.0, "must be a probability in [0, 1]"),
            ("mount_x", math.isfinite(self.mount_x), "must be finite (m)"),
        ]
        for name, ok, why in checks:
            if not ok:
                raise ValueError(f"{name} {why}, got {getattr(self, name)!r}")

    def angles(self) -> np.ndarray:
        """Beam angles (radians, float64 ``(num_beams,)``) in the sensor frame, CCW from the heading.

        The first beam is at ``-fov/2``; for ``fov < 360°`` the last is at ``+fov/2`` (endpoint
        included), for ``fov = 360°`` the beams are evenly spaced from -180° with the endpoint
        excluded (so that no direction is scanned twice).
        """
        half = math.radians(self.fov_deg) / 2.0
        if self.fov_deg >= 360.0:
            return -math.pi + 2.0 * math.pi * np.arange(self.num_beams) / self.num_beams
        if self.num_beams == 1:
            return np.zeros(1)
        return np.linspace(-half, half, self.num_beams)


# ---------------------------------------------------------------------------------------- caster
class RayCaster:
    """Exact 2-D ray casting against static wall segments, with a uniform-grid accelerator.

    Args:
        segments: ``(S, 4)`` rows ``[x1, y1, x2, y2]`` (metres, world frame), e.g. ``world.segments()``.
        colors: ``(S, 3)`` uint8 RGB per segment (default mid grey).
        cell_size: grid cell edge (metres); default chosen from the segment density
            (see :meth:`auto_cell_size`). Grown if the grid would exceed ``MAX_GRID_CELLS`` cells.

    Attributes:
        segments, colors: the inputs (float64 / uint8 copies).
        cell_size: the grid cell edge used (m); ``grid_shape``: ``(ny, nx)``; ``grid_origin``: lower-left (m).
    """

    def __init__(self, segments, colors=None, cell_size: float | None = None):
        segs = np.ascontiguousarray(np.asarray(segments, np.float64).reshape(-1, 4))
        if not np.all(np.isfinite(segs)):
            raise ValueError("segments must be finite")
        if colors is None:
            colors = np.full((len(segs), 3), 160, np.uint8)
        colors = np.ascontiguousarray(np.asarray(colors).reshape(-1, 3)).astype(np.uint8)
        if len(colors) != len(segs):
            raise ValueError(f"colors has {len(colors)} rows for {len(segs)} segments")
        self.segments = segs
        self.colors = colors
        if len(segs):
            xmin = float(min(segs[:, 0].min(), segs[:, 2].min()))
            xmax = float(max(segs[:, 0].max(), segs[:, 2].max()))
            ymin = float(min(segs[:, 1].min(), segs[:, 3].min()))
            ymax = float(max(segs[:, 1].max(), segs[:, 3].max()))
        else:
            xmin = ymin = 0.0
            xmax = ymax = 1.0
        h = float(cell_size) if cell_size is not None else self.auto_cell_size(segs)
        if not h > 0:
            raise ValueError(f"cell_size must be > 0 m, got {cell_size!r}")
        while True:
            nx = int(math.floor((xmax - xmin) / h)) + 3  # one margin cell on each side
            ny = int(math.floor((ymax - ymin) / h)) + 3
            if nx * ny <= MAX_GRID_CELLS:
                break
            h *= 1.25
        self.cell_size = h
        self.grid_origin = (xmin - h, ymin - h)
        self.grid_shape = (ny, nx)
        scale = max(abs(xmin), abs(xmax), abs(ymin), abs(ymax), 1.0)
        # cell enlargement: covers rounding and hits up to U_EPS beyond a segment's ends
        max_len = float(np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]).max()) if len(segs) else 0.0
        eps = 1e-7 * h + 2.0 * U_EPS * max_len + 1e-12 * scale
        self._grid = (self.grid_origin[0], self.grid_origin[1], h, nx, ny)
        self._cell_start, self._cell_idx, cell_seg = _build_grid(segs, self.grid_origin[0], self.grid_origin[1],
                                                                 h, nx, ny, eps)
        self._cell_seg = cell_seg.reshape(-1)  # flat [x1, y1, ex, ey] * K: cheaper indexing in the kernel

    @classmethod
    def from_world(cls, world, cell_size: float | None = None) -> RayCaster:
        """A caster over ``world.segments()`` with ``world.segment_colors()``."""
        return cls(world.segments(), world.segment_colors(), cell_size=cell_size)

    @staticmethod
    def auto_cell_size(segments) -> float:
        """Default cell edge (m): the mean spacing of segments, ``sqrt(bbox area / S)``, clipped to [0.5, 2] m.

        Scan time is flat within about a factor of two of this (measured: ~150 long office walls
        → 1.8 m, 10,000 short pieces over 3,600–10,000 m² → 0.6–1 m).
        """
        segs = np.asarray(segments, float).reshape(-1, 4)
        if len(segs) == 0:
            return 1.0
        w = np.ptp(segs[:, [0, 2]])
        hgt = np.ptp(segs[:, [1, 3]])
        area = max(w, 1.0) * max(hgt, 1.0)
        return float(np.clip(math.sqrt(area / len(segs)), 0.5, 2.0))

    @property
    def num_segments(self) -> int:
        return len(self.segments)

    @property
    def grid_entries(self) -> int:
        """Total number of (cell, segment) entries in the grid."""
        return int(self._cell_idx.shape[0])

    def cast(self, origin_xy, angles_world, max_range: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Cast rays from one origin.

        Args:
            origin_xy: ``(2,)`` ray origin (m, world frame).
            angles_world: ``(N,)`` ray directions (rad, CCW from the world x axis).
            max_range: hits farther than this (m) are dropped.

        Returns:
            ``(dist, seg_index)``: float64 ``(N,)`` distances (m, ``inf`` for no hit) and int32
            ``(N,)`` indices into ``segments`` (``-1`` for no hit).
        """
        ang = np.ascontiguousarray(angles_world, np.float64).reshape(-1)
        dist = np.empty(ang.shape[0], np.float64)
        seg = np.empty(ang.shape[0], np.int32)
        ox, oy = float(origin_xy[0]), float(origin_xy[1])
        _cast_fan(ox, oy, ang, float(max_range), *self._grid, self._cell_start, self._cell_idx, self._cell_seg,
                  dist, seg)
        return dist, seg

    def cast_many(self, origins, angles, max_range: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Cast ``(M, N)`` rays: ``origins`` ``(M, 2)`` (m), ``angles`` ``(M, N)`` or ``(N,)`` (rad, world frame).

        Returns ``(dist (M, N) float64, seg_index (M, N) int32)`` as :meth:`cast`.
        """
        org = np.ascontiguousarray(origins, np.float64).reshape(-1, 2)
        ang = np.asarray(angles, np.float64)
        if ang.ndim == 1:
            ang = np.broadcast_to(ang, (org.shape[0], ang.shape[0]))
        ang = np.ascontiguousarray(ang)
        if ang.shape[0] != org.shape[0]:
            raise ValueError(f"angles has {ang.shape[0]} rows for {org.shape[0]} origins")
        dist = np.empty(ang.shape, np.float64)
        seg = np.empty(ang.shape, np.int32)
        _cast_fans(org, ang, float(max_range), *self._grid, self._cell_start, self._cell_idx, self._cell_seg,
                   dist, seg)
        return dist, seg


# ---------------------------------------------------------------------------------------- lidar
@dataclass
class LidarScan:
    """One scan (see the module docstring for the range semantics).

    Attributes:
        ranges: float32 ``(N,)`` readings (m): ``range_max`` = nothing seen, ``0`` = invalid.
        colors: uint8 ``(N, 3)`` RGB of the wall hit, ``0`` where the reading is not a hit.
        true_ranges: float64 ``(N,)`` noiseless distance to the first wall (m), ``inf`` if none within range_max.
        angles: float64 ``(N,)`` beam angles in the sensor frame (rad, CCW from the heading); read-only.
        seg_index: int32 ``(N,)`` index of the wall piece hit (noiseless), ``-1`` if none.
    """

    ranges: np.ndarray
    colors: np.ndarray
    true_ranges: np.ndarray
    angles: np.ndarray
    seg_index: np.ndarray | None = None


class Lidar:
    """A scanner mounted on the robot: ``scan(pose_world, rng)`` returns a :class:`LidarScan`.

    The sensor sits ``config.mount_x`` metres ahead of the robot's centre, facing forward.
    """

    def __init__(self, config: LidarConfig, raycaster: RayCaster):
        self.config = config
        self.raycaster = raycaster
        self._angles = np.ascontiguousarray(config.angles(), np.float64)
        self._angles.flags.writeable = False
        self._cos = np.cos(self._angles)
        self._sin = np.sin(self._angles)
        # largest float32 strictly below range_max: the upper clip of a noisy hit
        self._hit_max = float(np.nextafter(np.float32(config.range_max), np.float32(0.0)))
        self._dummy = np.zeros(config.num_beams)

    @property
    def angles(self) -> np.ndarray:
        """Beam angles (rad, sensor frame), read-only."""
        return self._angles

    def scan(self, pose_world: Pose2D, rng: np.random.Generator | None = None) -> LidarScan:
        """Scan from the robot pose ``pose_world`` (world frame); ``rng=None`` is noiseless."""
        config = self.config
        n = config.num_beams
        c, s = math.cos(pose_world.theta), math.sin(pose_world.theta)
        ox = pose_world.x + config.mount_x * c
        oy = pose_world.y + config.mount_x * s
        if rng is None:
            normals = uniforms = self._dummy
        else:
            normals = rng.standard_normal(n)
            uniforms = rng.random(n)
        true = np.empty(n, np.float64)
        seg = np.empty(n, np.int32)
        ranges = np.empty(n, np.float32)
        colors = np.empty((n, 3), np.uint8)
        rc = self.raycaster
        _scan_kernel(ox, oy, pose_world.theta, self._cos, self._sin, float(config.range_max), *rc._grid,
                     rc._cell_start, rc._cell_idx, rc._cell_seg, rc.colors, rng is not None,
                     normals, uniforms, float(config.range_noise_std), float(config.dropout_prob),
                     float(config.range_min), self._hit_max, true, seg, ranges, colors)
        return LidarScan(ranges=ranges, colors=colors, true_ranges=true, angles=self._angles, seg_index=seg)

