"""Line and corner features of an occupancy raster (step 2 of the P-SLAM predictor).

Walls, corridors and rooms are made of straight wall pieces (lines) that meet at corners; these
are the features the predictor registers (the "feature extraction" of P-SLAM's prediction, Chang et
al., IEEE T-RO 2007).

Frames and units
----------------
Every feature is expressed in **continuous cell coordinates** of the raster it was extracted from:
``x = col``, ``y = row``, the centre of cell ``[row, col]`` at ``(col, row)``. Because row 0 is the
*lowest* y (:class:`~pslam.core.geometry.GridSpec`), this frame is a pure scaling + translation of
the world frame (no reflection): an angle measured with ``atan2(dy, dx)`` in cell coordinates is the
same angle in the world frame. Convert points with :func:`cells_to_world`. Lengths are in cells
unless the name ends in ``_m``.

Pipeline
--------
1. :func:`extract_lines`: probabilistic Hough transform (``cv2.HoughLinesP``) on the occupied mask,
   then *merging*: Hough pieces with the same direction (within ``merge_angle_deg``) and offset
   (within ``merge_offset``) are grouped, the occupied cells within ``merge_offset`` of the group's
   line are refitted by total least squares (direction = principal axis of the cells' scatter
   matrix, line through their centroid), and the cells' projections on the line are split where the
   gap exceeds ``max_gap``; every run of at least ``min_length`` cells is one segment.
2. :func:`extract_corners`: for every pair of segments whose directions differ by at least
   ``min_corner_angle_deg``, the intersection X of their infinite lines is a corner if it lies within
   ``corner_tol`` cells of both segments' extents. A segment contributes an *arm* on each side of X
   along which it extends at least ``min_arm`` cells (an L-corner has one arm per segment, a
   T-junction three arms, a crossing four); every pair of arms, one from each segment, is a corner
   ``(X, phi1, phi2)`` with ``phi2`` counter-clockwise from ``phi1`` by the *opening angle*
   ``delta = phi2 - phi1 in (0, pi)``. The ordered arm pair makes the corner's orientation
   unambiguous, which is what lets one corner correspondence fix a rigid transform
   (:mod:`pslam.agent.prediction.registration`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from pslam.agent.prediction.feature_kernels import box_pairs, wall_segments
from pslam.core.geometry import GridSpec, wrap_angle
from pslam.core.tristate import OCCUPIED, check_tristate

#: The robust refit of a wall's segment: cells within this many cells of the previous fit, redone this often.
_FIT_TOL, _FIT_ITERS = 0.8, 2


@dataclass(frozen=True)
class FeatureParams:
    """Parameters of line and corner extraction (lengths in cells, angles in degrees).

    ``hough_threshold``: accumulator votes (cells) for a Hough line. ``hough_theta_deg``: angular
    step of the Hough accumulator. ``min_length``: shortest segment kept (cells). ``max_gap``:
    largest gap (cells) bridged inside one segment. ``merge_angle_deg`` / ``merge_offset``: Hough
    pieces this close in direction / perpendicular offset are one wall. ``min_corner_angle_deg``:
    lines closer than this to parallel do not make corners. ``corner_tol``: how far (cells) the
    intersection may lie beyond a segment's end. ``min_arm``: shortest arm (cells) of a corner.
    ``use_ends``: also use free wall ends as one-armed control points (:func:`extract_ends`).
    """

    hough_threshold: int = 8
    hough_theta_deg: float = 0.5
    min_length: float = 6.0
    max_gap: float = 2.5
    merge_angle_deg: float = 4.0
    merge_offset: float = 1.5
    min_corner_angle_deg: float = 30.0
    corner_tol: float = 2.5
    min_arm: float = 4.0
    use_ends: bool = False

    def __post_init__(self):
        for name in ("min_length", "max_gap", "merge_offset", "corner_tol", "min_arm", "hough_theta_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"FeatureParams.{name} must be a finite value > 0, got {v!r}")
        if int(self.hough_threshold) < 1:
            raise ValueError(f"FeatureParams.hough_threshold must be >= 1, got {self.hough_threshold!r}")
        if not 0 < self.merge_angle_deg < 45:
            raise ValueError(f"FeatureParams.merge_angle_deg must be in (0, 45), got {self.merge_angle_deg!r}")
        if not 0 < self.min_corner_angle_deg < 90:
            raise ValueError("FeatureParams.min_corner_angle_deg must be in (0, 90), "
                             f"got {self.min_corner_angle_deg!r}")


@dataclass
class Lines:
    """Line segments in cell coordinates (``x = col``, ``y = row``).

    ``p0``, ``p1``: ``(n, 2)`` end points; ``angle``: ``(n,)`` direction of ``p1 - p0`` in
    ``[0, pi)`` (radians; undirected lines); ``length``: ``(n,)`` cells; ``support``: ``(n,)``
    occupied cells on the segment.
    """

    p0: np.ndarray
    p1: np.ndarray
    angle: np.ndarray
    length: np.ndarray
    support: np.ndarray

    def __len__(self) -> int:
        return len(self.angle)

    @classmethod
    def empty(cls) -> Lines:
        z = np.zeros((0, 2))
        return cls(z, z.copy(), np.zeros(0), np.zeros(0), np.zeros(0, np.int64))

    @property
    def direction(self) -> np.ndarray:
        """Unit vectors ``(n, 2)`` from ``p0`` to ``p1``."""
        return np.stack([np.cos(self.angle), np.sin(self.angle)], -1)


@dataclass
class Corners:
    """Corners ``(X, phi1, phi2)`` in cell coordinates.

    ``xy``: ``(n, 2)`` intersection points (``x = col``, ``y = row``); ``phi``: ``(n, 2)`` arm
    directions (radians, world-equivalent angles) with ``phi[:, 1] = phi[:, 0] + opening``;
    ``opening``: ``(n,)`` in ``(0, pi)``; ``lines``: ``(n, 2)`` indices of the two segments.
    """

    xy: np.ndarray
    phi: np.ndarray
    opening: np.ndarray
    lines: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))

    def __len__(self) -> int:
        return len(self.opening)

    @classmethod
    def empty(cls) -> Corners:
        return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2), np.int64))

    def subset(self, mask) -> Corners:
        return Corners(self.xy[mask], self.phi[mask], self.opening[mask], self.lines[mask])


@dataclass
class MapFeatures:
    """Lines and corners of one raster, with the raster shape they came from."""

    lines: Lines
    corners: Corners
    shape: tuple[int, int]


def cells_to_world(xy, spec: GridSpec) -> np.ndarray:
    """World metres ``(n, 2)`` of cell-coordinate points ``(n, 2)`` (``x = col``, ``y = row``):
    ``X = origin_x + (x + 0.5)·res``, ``Y = origin_y + (y + 0.5)·res``."""
    xy = np.asarray(xy, float)
    return np.stack([spec.origin_x + (xy[..., 0] + 0.5) * spec.resolution,
                     spec.origin_y + (xy[..., 1] + 0.5) * spec.resolution], -1)


def _as_occupied(occ) -> np.ndarray:
    """A 2-D boolean occupied mask as is, or the occupied cells of a tri-state raster."""
    a = np.asarray(occ)
    if a.ndim == 2 and a.dtype == np.bool_:
        return a
    return check_tristate(a, "occupied") == OCCUPIED


def extract_lines(occupied, params: FeatureParams | None = None) -> Lines:
    """Wall segments of an occupied mask (bool, or tri-state int8 where ``1`` = occupied).

    Hough pieces are merged and refitted as described in the module docstring (the loop over the
    pieces is :func:`~pslam.agent.prediction.feature_kernels.wall_segments`). The total-least-
    squares fit of the cells ``q_k`` of one wall: centroid ``m = mean(q_k)``, direction ``d`` = unit
    eigenvector of the largest eigenvalue of ``sum (q_k - m)(q_k - m)^T``; the segment spans the
    cells' projections ``s_k = d·(q_k - m)`` from ``min s_k`` to ``max s_k``, after the fit is
    redone twice on the cells within 0.8 cells of the previous one (so that the first cells of a
    perpendicular wall, which fall inside the merge band at a corner, do not tilt a short segment).
    """
    p = params or FeatureParams()
    occ = _as_occupied(occupied)
    if not occ.any():
        return Lines.empty()
    img = occ.astype(np.uint8) * 255
    raw = cv2.HoughLinesP(img, 1.0, math.radians(p.hough_theta_deg), int(p.hough_threshold),
                          minLineLength=float(p.min_length), maxLineGap=float(p.max_gap))
    if raw is None or len(raw) == 0:
        return Lines.empty()
    seg = raw.reshape(-1, 4).astype(np.float64)
    a0, a1 = seg[:, :2], seg[:, 2:]
    d = a1 - a0
    ln = np.hypot(d[:, 0], d[:, 1])
    keep = ln > 0
    a0, a1, d, ln = a0[keep], a1[keep], d[keep], ln[keep]
    ang = np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi)
    order = np.argsort(-ln, kind="stable")
    a0, a1, ang = a0[order], a1[order], ang[order]
    ys, xs = np.nonzero(occ)
    p0, p1, support = wall_segments(xs.astype(np.float64), ys.astype(np.float64), a0, a1, ang, 0.5 * (a0 + a1),
                                    math.radians(p.merge_angle_deg), float(p.merge_offset), float(p.min_length),
                                    float(p.max_gap), _FIT_TOL, _FIT_ITERS)
    if not len(p0):
        return Lines.empty()
    d = p1 - p0
    ang = np.arctan2(d[:, 1], d[:, 0])
    flip = (ang < 0) | (ang >= np.pi)
    p0[flip], p1[flip] = p1[flip].copy(), p0[flip].copy()
    d = p1 - p0
    ang = np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi)
    return Lines(p0, p1, ang, np.hypot(d[:, 0], d[:, 1]), support)


def extract_corners(lines: Lines, params: FeatureParams | None = None) -> Corners:
    """Corners where pairs of segments meet (see module docstring), vectorised over all pairs.

    For segments ``i`` (point ``a_i``, unit direction ``d_i``, length ``L_i``) and ``j``, X solves
    ``a_i + s_i d_i = a_j + s_j d_j``. It is a corner if ``-tol <= s_i <= L_i + tol`` (same for
    ``j``); the arm ``+d_i`` exists when ``L_i - s_i >= min_arm`` and ``-d_i`` when
    ``s_i >= min_arm``.
    """
    p = params or FeatureParams()
    n = len(lines)
    if n < 2:
        return Corners.empty()
    i, j = box_pairs(lines, p.corner_tol + 1.0)
    d = lines.direction
    di, dj = d[i], d[j]
    cross = di[:, 0] * dj[:, 1] - di[:, 1] * dj[:, 0]          # sin of the angle between them
    ok = np.abs(cross) >= math.sin(math.radians(p.min_corner_angle_deg))
    i, j, di, dj, cross = i[ok], j[ok], di[ok], dj[ok], cross[ok]
    if len(i) == 0:
        return Corners.empty()
    ai, aj = lines.p0[i], lines.p0[j]
    w = aj - ai
    si = (w[:, 0] * dj[:, 1] - w[:, 1] * dj[:, 0]) / cross
    sj = (w[:, 0] * di[:, 1] - w[:, 1] * di[:, 0]) / cross
    Li, Lj = lines.length[i], lines.length[j]
    tol = p.corner_tol
    ok = (si >= -tol) & (si <= Li + tol) & (sj >= -tol) & (sj <= Lj + tol)
    i, j, di, dj, si, sj, Li, Lj = i[ok], j[ok], di[ok], dj[ok], si[ok], sj[ok], Li[ok], Lj[ok]
    x = lines.p0[i] + si[:, None] * di
    ang_i = np.arctan2(di[:, 1], di[:, 0])
    ang_j = np.arctan2(dj[:, 1], dj[:, 0])
    xy, phi, opening, pairs = [], [], [], []
    for sgi, has_i in ((1.0, Li - si >= p.min_arm), (-1.0, si >= p.min_arm)):
        for sgj, has_j in ((1.0, Lj - sj >= p.min_arm), (-1.0, sj >= p.min_arm)):
            m = has_i & has_j
            if not m.any():
                continue
            a = ang_i[m] + (0.0 if sgi > 0 else np.pi)
            b = ang_j[m] + (0.0 if sgj > 0 else np.pi)
            delta = wrap_angle(b - a)
            first = np.where(delta > 0, a, b)
            op = np.abs(delta)
            xy.append(x[m])
            phi.append(np.stack([first, first + op], -1))
            opening.append(op)
            pairs.append(np.stack([i[m], j[m]], -1))
    if not xy:
        return Corners.empty()
    phi = np.concatenate(phi)
    phi = wrap_angle(phi)
    return Corners(np.concatenate(xy), phi, np.concatenate(opening), np.concatenate(pairs))


def extract_ends(lines: Lines, corners: Corners, params: FeatureParams | None = None) -> Corners:
    """Free wall ends (door jambs, wall stubs) as one-armed control points.

    Each segment end farther than ``corner_tol + 1`` cells from every corner is an end ``(X, φ)``
    with its arm ``φ`` pointing from the end into the segment; it is stored like a corner with
    ``phi = (φ, φ)`` and ``opening = 0`` and ``lines = (i, -1)``, so that ends match only ends
    (their opening angles agree) and one end correspondence fixes a rigid transform as a corner does.
    """
    p = params or FeatureParams()
    n = len(lines)
    if n == 0:
        return Corners.empty()
    pts = np.concatenate([lines.p0, lines.p1])                     # (2n, 2)
    d = lines.direction
    arm = np.concatenate([np.arctan2(d[:, 1], d[:, 0]), np.arctan2(-d[:, 1], -d[:, 0])])
    seg = np.concatenate([np.arange(n), np.arange(n)])
    if len(corners):
        dist = np.hypot(*(pts[:, None, :] - corners.xy[None, :, :]).transpose(2, 0, 1)).min(axis=1)
        free = dist > p.corner_tol + 1.0
    else:
        free = np.ones(len(pts), bool)
    free &= lines.length[seg] >= p.min_arm
    a = arm[free]
    return Corners(pts[free], np.stack([a, a], -1), np.zeros(int(free.sum())),
                   np.stack([seg[free], np.full(int(free.sum()), -1)], -1))


def extract_features(occupied, params: FeatureParams | None = None) -> MapFeatures:
    """:func:`extract_lines`, then :func:`extract_corners` and
    (``params.use_ends``) :func:`extract_ends`, on one raster. ``MapFeatures.corners`` holds the
    corners followed by the ends (``opening == 0``)."""
    p = params or FeatureParams()
    occ = _as_occupied(occupied)
    lines = extract_lines(occ, p)
    corners = extract_corners(lines, p)
    if p.use_ends:
        ends = extract_ends(lines, corners, p)
        if len(ends):
            corners = Corners(np.concatenate([corners.xy, ends.xy]), np.concatenate([corners.phi, ends.phi]),
                              np.concatenate([corners.opening, ends.opening]),
                              np.concatenate([corners.lines, ends.lines]))
    return MapFeatures(lines, corners, occ.shape)
