"""Sub-cell refinement of a loop closure: point-to-line ICP with oriented normals, and its information.

The branch-and-bound matcher (:mod:`pslam.agent.slam.loop_closure`) is exact on a lattice of one
grid cell (0.05 m) and one angular step, and along a wall the score is flat over the cells the
wall's endpoints fall in, so its best leaf can be a cell off the truth: in the simulated office,
with submaps and queries built from the *true* poses, 8 of the first 20 closures came out 50 mm
off in one axis (mean error 33 mm; refined: 3-4 mm). Cartographer follows its branch and bound
with a continuous (Ceres) scan-to-submap refinement; this module is that step, as a point-to-line
ICP (Censi, "An ICP variant using a point-to-line metric", ICRA 2008) on *surfels*: beam endpoints
with the wall normal estimated from their neighbouring beams in the same scan (so the two faces of
a thin wall, a few centimetres apart, keep apart: each surfel's normal points towards the sensor
that saw it, and a query surfel only pairs with a submap surfel whose normal agrees).

Information. The Gauss–Newton matrix ``H = sum_i w_i J_i^T J_i`` of the converged fit knows which
directions the structure constrains: along a featureless corridor ``H`` is nearly singular in the
corridor's direction. The loop edge's information is ``H`` scaled to ``n_eff`` independent
points of ``point_sd`` m (``H / (n · point_sd^2) · n_eff``: neighbouring points on one wall are
not independent errors, and the submap's own shape carries the filter's error) plus the isotropic
information the edge had without refinement, so a direction the scan does not constrain keeps the
old, loose information. ``n_eff`` = 7 was calibrated on the simulated office (seeds 0 and 1 of
``pslam slam office --backend graph``) with the loop edges anchored at their submap's first node:
their ``e^T Ω e`` against the true relative poses then had a median of 1.8 / 2.6, that of a χ²
with 3 degrees of freedom (2.37). With the edges anchored at the nearest submap node (the default,
:meth:`~pslam.agent.slam.graph_backend.GraphBackend._add_loop`) the same runs give 0.83 / 0.64
(``python benchmarks/closure_accuracy.py``): the information is about 3x conservative there; it
was not re-tuned. Checked, not tuned, on generated offices 5-7 and the CARMEN logs (docs/slam.md).

Frames: points and poses as in :mod:`pslam.agent.slam.loop_closure` (query points in the query
node's sensor frame, submap points in the anchor's frame, the pose the query's in the anchor's
frame), metres / radians.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from pslam.agent.slam.field_kernels import solve_sym3


@dataclass(frozen=True)
class RefineConfig:
    """``max_pair_m``: farthest correspondence; ``min_normal_dot``: cosine of the largest angle
    between paired normals; ``huber_m``: residuals beyond it are down-weighted (Huber);
    ``iterations`` / ``min_pairs``: Gauss–Newton iterations / correspondences needed;
    ``max_shift_xy`` / ``max_shift_theta``: the refined pose must stay this close to the matcher's
    (about one lattice cell and step; a fit that leaves it, or finds too few pairs, rejects the
    closure); ``point_sd`` / ``n_eff``:
    see the module docstring. Surfels: ``max_beam_gap`` m between neighbouring endpoints,
    ``max_bend`` m off the line through the two neighbours."""

    max_pair_m: float = 0.2
    min_normal_dot: float = 0.7
    huber_m: float = 0.03
    iterations: int = 20
    min_pairs: int = 40
    max_shift_xy: float = 0.08
    max_shift_theta: float = math.radians(1.5)
    point_sd: float = 0.02
    n_eff: float = 7.0
    max_beam_gap: float = 0.3
    max_bend: float = 0.03


def beam_surfels(ranges, angles, valid, config: RefineConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(points, normals)`` ``(n, 2)`` (sensor frame) of the beams whose two neighbours in the
    scan are valid, within ``max_beam_gap`` and nearly collinear with them (``max_bend``); the
    normal is perpendicular to the line through the neighbours, pointing towards the sensor."""
    r = np.asarray(ranges, np.float64)
    a = np.asarray(angles, np.float64)
    ok = np.asarray(valid, bool)
    p = np.stack([r * np.cos(a), r * np.sin(a)], 1)
    if len(p) < 3:
        return np.zeros((0, 2)), np.zeros((0, 2))
    prev, mid, nxt = p[:-2], p[1:-1], p[2:]
    good = ok[:-2] & ok[1:-1] & ok[2:]
    g1 = np.hypot(*(mid - prev).T)
    g2 = np.hypot(*(nxt - mid).T)
    t = nxt - prev
    L = np.hypot(*t.T)
    good &= (g1 <= config.max_beam_gap) & (g2 <= config.max_beam_gap) & (L > 0)
    Ls = np.where(L > 0, L, 1.0)
    bend = np.abs((mid - prev)[:, 0] * t[:, 1] - (mid - prev)[:, 1] * t[:, 0]) / Ls
    good &= bend <= config.max_bend
    n = np.stack([-t[:, 1], t[:, 0]], 1) / Ls[:, None]
    n[(n * mid).sum(1) > 0] *= -1.0                 # towards the sensor at the origin
    return mid[good], n[good]


class SurfelCloud:
    """Surfels of a submap (anchor frame) with a bucket grid for the neighbour search, built on first
    use: cells of ``cell`` m (the refinement's ``max_pair_m``) over the surfels' extent, the surfel
    indices sorted by cell (``start[c]:start[c + 1]`` are cell c's)."""

    def __init__(self, points: np.ndarray, normals: np.ndarray):
        self.points = np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 2))
        self.normals = np.ascontiguousarray(np.asarray(normals, np.float64).reshape(-1, 2))
        self._grid = None

    def __len__(self) -> int:
        return len(self.points)

    def grid(self, cell: float) -> tuple:
        """``(origin (2,), cell, width, height, start, order)`` of the bucket grid (module use)."""
        if self._grid is None or self._grid[1] != cell:
            lo = self.points.min(0) if len(self.points) else np.zeros(2)
            ij = np.floor((self.points - lo) / cell).astype(np.int64)
            w, h = (int(ij[:, 0].max()) + 1, int(ij[:, 1].max()) + 1) if len(ij) else (1, 1)
            key = ij[:, 1] * w + ij[:, 0]
            order = np.argsort(key, kind="stable").astype(np.int64)
            start = np.searchsorted(key[order], np.arange(w * h + 1)).astype(np.int64)
            self._grid = (lo.astype(np.float64), float(cell), w, h, start, order)
        return self._grid

    def __getstate__(self) -> dict:
        """Pickled without the bucket grid (built again on demand)."""
        return {**self.__dict__, "_grid": None}

    def drop_grid(self) -> None:
        """Drop the bucket grid (rebuilt on the next use)."""
        self._grid = None


@dataclass
class Refined:
    """Where the fit went (``fitted``, anchor frame; None when it failed), its Gauss–Newton matrix
    ``H`` (unscaled, ``(3, 3)``), the number of correspondences and the outcome (``reason``: ``ok``,
    ``left the cell``, ``few surfels``, ``few pairs``, ``singular``)."""

    fitted: np.ndarray | None
    H: np.ndarray | None
    pairs: int
    reason: str

    @property
    def pose(self) -> np.ndarray | None:
        """The refined pose, None unless the fit converged within the matcher's cell."""
        return self.fitted if self.reason == "ok" else None

    def information(self, config: RefineConfig, floor: np.ndarray) -> np.ndarray:
        """Loop-edge information: ``H`` scaled as the module docstring says, plus ``floor``, for the
        error the pose graph uses (:class:`~pslam.agent.slam.pose_graph.PoseGraph` edges: the
        translation error in the frame of the edge's measurement, i.e. of the query node, which
        does not change when the edge is re-anchored): ``H`` is for additive perturbations in the
        anchor's frame, so its translation block is rotated by ``-theta`` of the fitted pose."""
        c, s = math.cos(self.fitted[2]), math.sin(self.fitted[2])
        C = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        return floor + C @ self.H @ C.T * (config.n_eff / (max(self.pairs, 1) * config.point_sd ** 2))


def refine(cloud: SurfelCloud, points: np.ndarray, normals: np.ndarray, pose, config: RefineConfig) -> Refined:
    """Point-to-line ICP of query surfels ``points`` / ``normals`` (query sensor frame) against
    ``cloud`` from ``pose`` (the matcher's, anchor frame); see the module docstring."""
    q = np.asarray(points, np.float64).reshape(-1, 2)
    qn = np.asarray(normals, np.float64).reshape(-1, 2)
    start = np.asarray(pose, np.float64).reshape(3)
    if len(cloud) < config.min_pairs or len(q) < config.min_pairs:
        return Refined(None, None, 0, "few surfels")
    lo, cell, gw, gh, gstart, order = cloud.grid(float(config.max_pair_m))
    x = start.copy()
    H = np.zeros((3, 3))
    status, m = _icp(q, qn, cloud.points, cloud.normals, lo, cell, gw, gh, gstart, order, x, H,
                     int(config.iterations), float(config.max_pair_m), float(config.min_normal_dot),
                     float(config.huber_m), int(config.min_pairs))
    if status == 1:
        return Refined(None, None, m, "few pairs")
    if status == 2:
        return Refined(None, None, m, "singular")
    shift = x - start
    if math.hypot(shift[0], shift[1]) > config.max_shift_xy or abs(shift[2]) > config.max_shift_theta:
        return Refined(x, H, m, "left the cell")
    return Refined(x, H, m, "ok")


@njit(cache=True, nogil=True)
def _icp(q, qn, sp, sn, lo, cell, gw, gh, gstart, order, x, H, iterations, max_pair, min_dot, huber, min_pairs):
    """Gauss–Newton point-to-line ICP of :func:`refine`, in place on ``x`` (pose) and ``H``. Each
    query surfel pairs with the nearest compatible (normals' dot ≥ ``min_dot``) of its 4 nearest
    submap surfels closer than ``max_pair`` (none if none of the 4 is). Returns ``(status, pairs)``:
    0 done, 1 too few pairs, 2 singular."""
    nq = q.shape[0]
    m = 0
    kd = np.empty(4)
    ki = np.empty(4, np.int64)
    pair = np.empty(nq, np.int64)
    tq = np.empty((nq, 2))
    A = np.zeros((3, 3))
    g = np.empty(3)
    dx = np.empty(3)
    bound2 = max_pair * max_pair
    for _ in range(iterations):
        c, s = math.cos(x[2]), math.sin(x[2])
        m = 0
        for i in range(nq):
            px = c * q[i, 0] - s * q[i, 1] + x[0]
            py = s * q[i, 0] + c * q[i, 1] + x[1]
            tq[i, 0] = px
            tq[i, 1] = py
            nx = c * qn[i, 0] - s * qn[i, 1]
            ny = s * qn[i, 0] + c * qn[i, 1]
            # the 4 nearest within the bound, by insertion into a sorted buffer
            nk = 0
            ci = int(math.floor((px - lo[0]) / cell))
            cj = int(math.floor((py - lo[1]) / cell))
            for dj in range(-1, 2):
                jj = cj + dj
                if jj < 0 or jj >= gh:
                    continue
                for di in range(-1, 2):
                    ii = ci + di
                    if ii < 0 or ii >= gw:
                        continue
                    b = jj * gw + ii
                    for t in range(gstart[b], gstart[b + 1]):
                        k = order[t]
                        d2 = (sp[k, 0] - px) ** 2 + (sp[k, 1] - py) ** 2
                        if d2 >= bound2 or (nk == 4 and d2 >= kd[3]):
                            continue
                        pos = nk if nk < 4 else 3
                        while pos > 0 and (kd[pos - 1] > d2 or (kd[pos - 1] == d2 and ki[pos - 1] > k)):
                            if pos < 4:
                                kd[pos] = kd[pos - 1]
                                ki[pos] = ki[pos - 1]
                            pos -= 1
                        kd[pos] = d2
                        ki[pos] = k
                        if nk < 4:
                            nk += 1
            pair[i] = -1
            for t in range(nk):
                k = ki[t]
                if sn[k, 0] * nx + sn[k, 1] * ny >= min_dot:
                    pair[i] = k
                    m += 1
                    break
        if m < min_pairs:
            return 1, m
        h00 = h01 = h02 = h11 = h12 = h22 = 0.0
        g0 = g1 = g2 = 0.0
        for i in range(nq):
            k = pair[i]
            if k < 0:
                continue
            n0, n1 = sn[k, 0], sn[k, 1]
            r = (tq[i, 0] - sp[k, 0]) * n0 + (tq[i, 1] - sp[k, 1]) * n1
            j2 = n1 * (tq[i, 0] - x[0]) - n0 * (tq[i, 1] - x[1])
            w = min(1.0, huber / max(abs(r), 1e-12))
            h00 += w * n0 * n0
            h01 += w * n0 * n1
            h02 += w * n0 * j2
            h11 += w * n1 * n1
            h12 += w * n1 * j2
            h22 += w * j2 * j2
            g0 += w * n0 * r
            g1 += w * n1 * r
            g2 += w * j2 * r
        H[0, 0], H[0, 1], H[0, 2] = h00, h01, h02
        H[1, 0], H[1, 1], H[1, 2] = h01, h11, h12
        H[2, 0], H[2, 1], H[2, 2] = h02, h12, h22
        A[0, 0], A[0, 1], A[0, 2] = h00 + 1e-9, h01, h02
        A[1, 1], A[1, 2], A[2, 2] = h11 + 1e-9, h12, h22 + 1e-9
        g[0], g[1], g[2] = g0, g1, g2
        if not solve_sym3(A, g, dx):
            return 2, m
        d0, d1, d2 = dx[0], dx[1], dx[2]
        x[0] -= d0
        x[1] -= d1
        x[2] -= d2
        if max(abs(d0), abs(d1)) < 1e-5 and abs(d2) < 1e-6:
            break
    return 0, m
