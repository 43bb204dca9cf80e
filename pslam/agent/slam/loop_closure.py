"""Loop-closure search: submaps and a branch-and-bound correlative scan matcher.

**Submaps.** A :class:`Submap` is a run of consecutive pose-graph nodes (``submap_travel`` m of
travel, at most ``submap_nodes`` nodes) whose beam endpoints are kept in the frame of its first
node (the *anchor*), as Cartographer's submaps are, and rendered on demand into a *likelihood
grid*: for each cell
``G(c) = exp(-d(c)^2 / 2 sigma^2)`` with ``d`` the distance (``cv2.distanceTransform``) to the
nearest cell holding a beam endpoint, ``sigma = field_sigma`` m. Cells are ``resolution`` m; row 0 =
lowest y, as :class:`~pslam.core.geometry.GridSpec`.

**Matcher** (Olson, "Real-time correlative scan matching", ICRA 2009; the branch-and-bound of
Hess et al., "Real-time loop closure in 2D LIDAR SLAM", ICRA 2016, sec. V). A query point set
(sensor frame of the query node) is scored at pose ``T`` by ``S(T) = mean_i G(T p_i)`` (points off
the grid score 0). Every pose in a window (``+- window_xy`` m, ``+- window_theta`` rad, angular step
``acos(1 - r^2 / 2 d_max^2)`` with ``d_max`` the 95th percentile of the points' ranges, so the
farthest points move about one cell a step) is a leaf; precomputed grids
``G_h(c) = max G(c + [0, 2^h)^2)`` bound the score of a whole ``2^h x 2^h`` block of translations,
and a depth-first search expands the best bounds first and prunes blocks whose bound is below the
best leaf found (or ``min_score``). The search is exact on the discretised window.

**Acceptance** (all must hold): (1) the best score ``S1 >= min_score``; (2) ambiguity: the best
leaf *outside* a neighbourhood of the best (``exclusion_xy`` m / ``exclusion_theta`` rad, i.e. a
different peak) scores ``S2 < max_ambiguity * S1`` (a second B&B run with that bound as its
``min_score``); a corridor shifted by its period, a repeated room, scores as well as the true place
and is rejected here; (3) enough points (``min_points``). The pose graph's robust kernel is the
last line of defence against a wrong closure that passes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from pslam.agent.slam.scan_refinement import SurfelCloud
from pslam.core.geometry import Pose2D, compose, relative_pose


@dataclass(frozen=True)
class LoopClosureConfig:
    """Submap and search parameters (metres, radians). Defaults follow from the sensor and grid:
    ``resolution`` = the SLAM grid's 0.05 m, ``field_sigma`` two cells, the window grows with the
    travel between submap and query along the graph as ``window_xy = window_xy_min + drift_xy *
    travel`` (capped at ``window_xy_max``) and likewise for the heading
    (:meth:`~pslam.agent.slam.closure_search.ClosureSearch._drift_travel`); the drift rates are
    upper bounds of the RBPF's drift measured on the CARMEN logs (about 2 % of distance and
    0.012 deg/m). A best pose on the window's edge (``MatchResult.edge``) is matched again in a
    window twice as wide, and rejected if it is on that one's edge too."""

    resolution: float = 0.05
    field_sigma: float = 0.10
    submap_travel: float = 8.0
    submap_nodes: int = 80
    max_range: float = 12.0
    window_xy_min: float = 1.0
    window_xy_max: float = 12.0
    drift_xy: float = 0.025
    window_theta_min: float = math.radians(4.0)
    window_theta_max: float = math.radians(14.0)
    drift_theta: float = math.radians(0.015)
    min_score: float = 0.55
    max_ambiguity: float = 0.9
    exclusion_xy: float = 0.5
    exclusion_theta: float = math.radians(3.0)
    min_points: int = 80
    levels: int = 7


@dataclass(eq=False)
class Submap:
    """Nodes ``[first, last]`` of the graph, their endpoints in the frame of node ``first``.

    ``points`` ``(N, 2)`` (anchor frame, one a cell), ``rel`` the nodes' poses in the anchor frame
    when built (to tell when re-rendering is due), ``centre`` / ``radius`` (map frame, m) of the
    points' extent. The likelihood grid and its max pyramid are rendered on demand
    (:meth:`tables`) and dropped with :meth:`drop_tables` (a grid is ~1 MB; a long log has
    hundreds of submaps)."""

    first: int
    last: int
    points: np.ndarray
    rel: np.ndarray
    centre: np.ndarray
    radius: float
    surfels: SurfelCloud | None = None
    _tables: tuple | None = None
    _mid: np.ndarray | None = None

    @property
    def mid(self) -> np.ndarray:
        """The centre ``(x, y)`` of the points' extent in the anchor frame (m)."""
        if self._mid is None:
            self._mid = 0.5 * (self.points.min(0) + self.points.max(0))
        return self._mid

    def tables(self, config: LoopClosureConfig) -> tuple[np.ndarray, np.ndarray]:
        """``(origin, pyramid)``: the corner ``(x, y)`` of cell (0, 0) in the anchor frame and
        ``pyramid[h] = max G(c + [0, 2^h)^2)``, ``(levels + 1, H, W)`` float32 (h = 0 is ``G``;
        see :func:`_pyramid` for the padding)."""
        if self._tables is None:
            res, pts = config.resolution, self.points
            pad = 4 * config.field_sigma
            lo = np.floor((pts.min(0) - pad) / res) * res
            w, h = np.ceil((pts.max(0) + pad - lo) / res).astype(int) + 1
            hits = np.ones((h, w), np.uint8)
            ij = np.floor((pts - lo) / res).astype(np.int64)
            hits[ij[:, 1], ij[:, 0]] = 0
            d = cv2.distanceTransform(hits, cv2.DIST_L2, 5) * res
            grid = np.exp(-0.5 * (d / config.field_sigma) ** 2).astype(np.float32)
            self._tables = (lo - (1 << config.levels) * res, _pyramid(grid, config.levels))
        return self._tables

    def __getstate__(self) -> dict:
        """Pickled without the rendered tables (they are rendered again on demand)."""
        return {**self.__dict__, "_tables": None}

    def drop_tables(self) -> None:
        self._tables = None
        if self.surfels is not None:
            self.surfels.drop_grid()


def build_submap(first: int, last: int, poses: np.ndarray, points: list, config: LoopClosureConfig,
                 surfels: list | None = None) -> Submap:
    """Nodes ``first..last`` (``poses`` map frame, ``points[k]`` sensor-frame endpoints of node k)
    as a :class:`Submap` in node ``first``'s frame; ``surfels[k]``: node k's ``(points, normals)``
    (:func:`~pslam.agent.slam.scan_refinement.beam_surfels`) for the refinement, or None."""
    rel = relative_pose(poses[first], poses[first:last + 1])
    pts = np.concatenate([transform(rel[k - first], points[k]) for k in range(first, last + 1)]
                         + [np.zeros((0, 2))])
    pts = voxel_filter(pts, config.resolution) if len(pts) else np.zeros((1, 2))
    mid = 0.5 * (pts.min(0) + pts.max(0))
    radius = float(np.max(np.hypot(*(pts - mid).T)))
    centre = compose(poses[first], np.array([mid[0], mid[1], 0.0]))[:2]
    cloud = None
    if surfels is not None:
        cloud = SurfelCloud(*gather_surfels(rel, surfels[first:last + 1], config.resolution))
    return Submap(first, last, pts, rel, centre, radius, cloud)


def gather_surfels(rel: np.ndarray, surfels: list, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """The ``(points, normals)`` of several nodes' surfels carried by their poses ``rel`` into one
    frame, one surfel per ``voxel`` m cell and normal quadrant (so both faces of a thin wall stay)."""
    P, N = [np.zeros((0, 2))], [np.zeros((0, 2))]
    for pose, (p, n) in zip(rel, surfels):
        c, s = math.cos(pose[2]), math.sin(pose[2])
        R = np.array([[c, -s], [s, c]])
        P.append(p @ R.T + pose[:2])
        N.append(n @ R.T)
    P, N = np.concatenate(P), np.concatenate(N)
    if not len(P):
        return P, N
    quad = (np.floor(np.arctan2(N[:, 1], N[:, 0]) / (0.5 * math.pi)).astype(np.int64) + 2) % 4
    idx = voxel_first(P, voxel, quad)
    return P[idx], N[idx]


def _pyramid(grid: np.ndarray, levels: int) -> np.ndarray:
    """``G_h(r, c) = max grid[r:r + 2^h, c:c + 2^h]`` for h = 0..levels, zero outside the grid,
    on an array padded by ``K = 2^levels`` cells below and left (index ``r + K``), so that a
    block whose corner lies off the grid still bounds the part of it on the grid."""
    k_max = 1 << levels
    H, W = grid.shape
    base = cv2.copyMakeBorder(grid, k_max, k_max, k_max, k_max, cv2.BORDER_CONSTANT, value=0.0)
    out = np.empty((levels + 1, H + k_max, W + k_max), np.float32)
    out[0] = base[:H + k_max, :W + k_max]
    g, m = base, np.empty_like(base)
    for h in range(1, levels + 1):
        # a 2^h block is four 2^(h-1) blocks: G_h(r, c) = max G_(h-1) at (r, c), (r + s, c),
        # (r, c + s), (r + s, c + s), s = 2^(h-1), zero beyond the array (the values are >= 0)
        s = 1 << (h - 1)
        m[-s:] = g[-s:]
        np.maximum(g[:-s], g[s:], out=m[:-s])
        g = np.empty_like(base)
        g[:, -s:] = m[:, -s:]
        np.maximum(m[:, :-s], m[:, s:], out=g[:, :-s])
        out[h] = g[:H + k_max, :W + k_max]
    return out


def transform(pose, points: np.ndarray) -> np.ndarray:
    """Points ``(N, 2)`` from the frame of ``pose`` (``(x, y, theta)``) into its parent frame
    (:meth:`pslam.core.geometry.Pose2D.transform`)."""
    return Pose2D.from_array(pose).transform(points)


def voxel_filter(points: np.ndarray, size: float) -> np.ndarray:
    """One point per ``size`` m cell (the first), order kept."""
    if len(points) == 0:
        return points
    return points[voxel_first(points, size)]


def voxel_first(points: np.ndarray, size: float, sub=None) -> np.ndarray:
    """Indices (ascending) of the first point of every ``size`` m cell, or of every (cell, ``sub``)
    pair when ``sub`` gives each point a small non-negative class (< 4)."""
    key = np.floor(points / size).astype(np.int64)
    code = key[:, 0] * 1000003 + key[:, 1]
    if sub is not None:
        code = code * 4 + np.asarray(sub, np.int64)
    _, idx = np.unique(code, return_index=True)
    return np.sort(idx)


@dataclass
class MatchResult:
    """Best pose of the query in the submap (anchor) frame, its score, the second peak's score
    (``nan`` when none reached ``max_ambiguity * score``) and pose, whether it passed the tests,
    and whether the best pose lies on the search window's edge (the peak may lie beyond it)."""

    pose: np.ndarray
    score: float
    second: float
    accepted: bool
    reason: str
    second_pose: np.ndarray | None = None
    edge: bool = False


def match(submap: Submap, query_points: np.ndarray, guess, window_xy: float, window_theta: float,
          config: LoopClosureConfig) -> MatchResult:
    """Branch-and-bound search of ``query_points`` (sensor frame) around ``guess`` (query pose in
    the anchor frame) over ``+- window_xy`` m and ``+- window_theta`` rad; applies the acceptance
    tests of the module docstring."""
    pts = np.asarray(query_points, np.float64)
    nan = float("nan")
    if len(pts) < config.min_points:
        return MatchResult(np.asarray(guess, float), 0.0, nan, False, "few points")
    res = config.resolution
    d_max = max(float(np.percentile(np.hypot(pts[:, 0], pts[:, 1]), 95)), 4 * res)
    step = math.acos(max(-1.0, 1.0 - res * res / (2.0 * d_max * d_max)))
    na = int(math.ceil(window_theta / step))
    angles = guess[2] + step * np.arange(-na, na + 1)
    wc = int(math.ceil(window_xy / res))
    # cell coordinates of every rotated point with the window's lowest translation
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    gx = guess[0] + c * pts[:, 0] - s * pts[:, 1]
    gy = guess[1] + s * pts[:, 0] + c * pts[:, 1]
    origin, pyramid = submap.tables(config)
    cols = np.floor((gx - origin[0]) / res).astype(np.int64) - wc
    rows = np.floor((gy - origin[1]) / res).astype(np.int64) - wc
    levels = min(config.levels, max(1, int(math.ceil(math.log2(2 * wc + 1)))))
    pyr = pyramid[:levels + 1]
    best = _bnb(pyr, rows, cols, 2 * wc + 1, config.min_score, -1, 0, 0, 0, 0)
    if best[0] < 0:
        return MatchResult(np.asarray(guess, float), 0.0, nan, False, "score")
    score, a, dr, dc = best
    pose = np.array([guess[0] + (dc - wc) * res, guess[1] + (dr - wc) * res, angles[int(a)]])
    edge = a in (0, 2 * na) or dr in (0, 2 * wc) or dc in (0, 2 * wc)
    ex_c = int(round(config.exclusion_xy / res))
    ex_a = int(round(config.exclusion_theta / step))
    second = _bnb(pyr, rows, cols, 2 * wc + 1, config.max_ambiguity * score, int(a), int(dr), int(dc),
                  ex_c, ex_a)
    if second[0] >= 0:
        _, a2, dr2, dc2 = second
        pose2 = np.array([guess[0] + (dc2 - wc) * res, guess[1] + (dr2 - wc) * res, angles[int(a2)]])
        return MatchResult(pose, float(score), float(second[0]), False, "ambiguous", pose2, edge)
    return MatchResult(pose, float(score), nan, True, "ok", edge=edge)


@njit(cache=True, nogil=True)
def _score(grid, rows, cols, a, dr, dc):
    h, w = grid.shape
    tot = 0.0
    n = rows.shape[1]
    for i in range(n):
        r = rows[a, i] + dr
        c = cols[a, i] + dc
        if 0 <= r < h and 0 <= c < w:
            tot += grid[r, c]
    return tot / n


@njit(cache=True, nogil=True)
def _bnb(pyramid, rows, cols, size, min_score, ex_a0, ex_r0, ex_c0, ex_cells, ex_angles):
    """Depth-first branch and bound; returns ``(score, angle index, dr, dc)`` of the best leaf with
    score > ``min_score`` (score -1 when none). Leaves within ``ex_cells`` / ``ex_angles`` of
    ``(ex_a0, ex_r0, ex_c0)`` are skipped when ``ex_a0 >= 0`` (the second-peak search)."""
    top = len(pyramid) - 1
    k = 1 << top
    na = rows.shape[0]
    nt = (size + k - 1) // k
    cap = na * nt * nt + 64 * (top + 1)
    st_s = np.empty(cap)
    st_a = np.empty(cap, np.int64)
    st_r = np.empty(cap, np.int64)
    st_c = np.empty(cap, np.int64)
    st_h = np.empty(cap, np.int64)
    # top level, pushed in ascending score so the best is popped first
    m = na * nt * nt
    sc = np.empty(m)
    ia = np.empty(m, np.int64)
    ir = np.empty(m, np.int64)
    ic = np.empty(m, np.int64)
    j = 0
    for a in range(na):
        for r in range(nt):
            for c in range(nt):
                sc[j] = _score(pyramid[top], rows, cols, a, r * k, c * k)
                ia[j] = a
                ir[j] = r * k
                ic[j] = c * k
                j += 1
    order = np.argsort(sc)
    n = 0
    for q in order:
        if sc[q] > min_score:
            st_s[n] = sc[q]
            st_a[n] = ia[q]
            st_r[n] = ir[q]
            st_c[n] = ic[q]
            st_h[n] = top
            n += 1
    best = min_score
    ba, br, bc = -1, 0, 0
    cs = np.empty(4)
    cr = np.empty(4, np.int64)
    cc = np.empty(4, np.int64)
    while n > 0:
        n -= 1
        s, a, r, c, h = st_s[n], st_a[n], st_r[n], st_c[n], st_h[n]
        if s <= best:
            continue
        if h == 0:
            if ex_a0 >= 0 and abs(a - ex_a0) <= ex_angles and abs(r - ex_r0) <= ex_cells \
                    and abs(c - ex_c0) <= ex_cells:
                continue
            best, ba, br, bc = s, a, r, c
            continue
        half = 1 << (h - 1)
        m = 0
        for dr in range(2):
            for dc in range(2):
                rr = r + dr * half
                c2 = c + dc * half
                if rr >= size or c2 >= size:
                    continue
                cs[m] = _score(pyramid[h - 1], rows, cols, a, rr, c2)
                cr[m] = rr
                cc[m] = c2
                m += 1
        # push ascending so that the best child is expanded first
        for _ in range(m):
            lo = -1
            for t in range(m):
                if cs[t] > -1.0 and (lo < 0 or cs[t] < cs[lo]):
                    lo = t
            if cs[lo] > best:
                st_s[n] = cs[lo]
                st_a[n] = a
                st_r[n] = cr[lo]
                st_c[n] = cc[lo]
                st_h[n] = h - 1
                n += 1
            cs[lo] = -2.0
    if ba < 0:
        return -1.0, 0, 0, 0
    return best, ba, br, bc
