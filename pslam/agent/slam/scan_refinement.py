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
from scipy.spatial import cKDTree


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
    """Surfels of a submap (anchor frame) with a k-d tree built on first use."""

    def __init__(self, points: np.ndarray, normals: np.ndarray):
        self.points = np.asarray(points, np.float64).reshape(-1, 2)
        self.normals = np.asarray(normals, np.float64).reshape(-1, 2)
        self._tree = None

    def __len__(self) -> int:
        return len(self.points)

    @property
    def tree(self) -> cKDTree:
        if self._tree is None:
            self._tree = cKDTree(self.points)
        return self._tree

    def drop_tree(self) -> None:
        self._tree = None


@dataclass
class Refined:
    """The refined pose (anchor frame), its Gauss–Newton matrix ``H`` (unscaled, ``(3, 3)``) and the
    number of correspondences; ``pose`` None when the fit failed or left the matcher's cell."""

    pose: np.ndarray | None
    H: np.ndarray | None
    pairs: int
    reason: str

    def information(self, config: RefineConfig, floor: np.ndarray) -> np.ndarray:
        """Loop-edge information: ``H`` scaled as the module docstring says, plus ``floor``, for the
        error the pose graph uses (:class:`~pslam.agent.slam.pose_graph.PoseGraph` edges: the
        translation error in the frame of the edge's measurement, i.e. of the query node, which
        does not change when the edge is re-anchored): ``H`` is for additive perturbations in the
        anchor's frame, so its translation block is rotated by ``-theta`` of the refined pose."""
        c, s = math.cos(self.pose[2]), math.sin(self.pose[2])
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
    x = start.copy()
    sp, sn, tree = cloud.points, cloud.normals, cloud.tree
    rows = np.arange(len(q))
    H = None
    m = 0
    for _ in range(config.iterations):
        c, s = math.cos(x[2]), math.sin(x[2])
        R = np.array([[c, -s], [s, c]])
        tq = q @ R.T + x[:2]
        tn = qn @ R.T
        d, idx = tree.query(tq, k=4, distance_upper_bound=config.max_pair_m)
        valid = np.isfinite(d)
        idx = np.where(valid, idx, 0)
        compat = valid & ((sn[idx] * tn[:, None, :]).sum(-1) >= config.min_normal_dot)
        first = np.argmax(compat, 1)                  # the nearest compatible surfel
        has = compat[rows, first]
        m = int(has.sum())
        if m < config.min_pairs:
            return Refined(None, None, m, "few pairs")
        j = idx[rows, first][has]
        t, n = tq[has], sn[j]
        r = ((t - sp[j]) * n).sum(1)
        lever = t - x[:2]
        J = np.stack([n[:, 0], n[:, 1], n[:, 1] * lever[:, 0] - n[:, 0] * lever[:, 1]], 1)
        w = np.minimum(1.0, config.huber_m / np.maximum(np.abs(r), 1e-12))
        H = (J * w[:, None]).T @ J
        g = (J * w[:, None]).T @ r
        try:
            dx = -np.linalg.solve(H + 1e-9 * np.eye(3), g)
        except np.linalg.LinAlgError:
            return Refined(None, None, m, "singular")
        x += dx
        if max(abs(dx[0]), abs(dx[1])) < 1e-5 and abs(dx[2]) < 1e-6:
            break
    shift = x - start
    if math.hypot(shift[0], shift[1]) > config.max_shift_xy or abs(shift[2]) > config.max_shift_theta:
        return Refined(None, H, m, "left the cell")
    return Refined(x, H, m, "ok")
