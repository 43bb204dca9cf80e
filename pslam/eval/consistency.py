"""How well a trajectory overlays a log's scans where the robot came back: a score without ground truth.

The references of real logs are another SLAM system's output (GMapping's corrected poses), not
ground truth, so an ATE against them mixes the estimate's error with the reference's. This score
asks the laser data instead. With the scans placed at a trajectory's poses, every endpoint of a
scan is compared with the endpoints of the scans taken *before* it, at least ``gap_m`` metres of
travel earlier: the point-to-line distance to the line fitted through its nearest such
endpoints. Only revisits qualify, so the local accuracy every SLAM system has (and the
references' own jitter) hardly enters; what is measured is whether a place seen twice lines up.
A doubled corridor or a wing rotated against where the robot saw it before scores metres; two
views of the same wall at the right poses score the laser's noise. It is in the spirit of the
no-ground-truth map scores of the literature (mean map entropy, Droeschel et al.), restricted to
revisits.

Frames: poses are laser poses ``(x, y, theta)`` (m, rad) in any common frame; beams are
``(ranges, angles)`` in the laser frame. The same scans and the same revisit pairs (``travel``)
must be used for every trajectory compared.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class ConsistencyConfig:
    """``gap_m``: the least travel (m) between a scan and the earlier scans it is compared with;
    ``max_range``: endpoints beyond this (m) are not used; ``voxel``: one endpoint a cell of this
    size (m) per scan; ``k`` nearest earlier endpoints within ``radius`` (m) define the line (at
    least ``min_neighbours``); ``cap``: a distance (m) is counted as at most this; ``chunk_m``: the
    travel (m) of the scans queried against one tree of earlier endpoints. ``same_side``: only the
    neighbours seen from the query's side of their line count (each endpoint keeps the direction
    to the laser that saw it), so a wall's two faces, seen from its two sides, are not compared:
    with walls thinner than the voxel the two faces mix, and a trajectory that draws them into one
    line scores better than the true poses (docs/slam.md, "Revisit consistency, each face from its
    side"). Off by default, so that the figures published with the mixed score stay comparable."""

    gap_m: float = 15.0
    max_range: float = 12.0
    voxel: float = 0.05
    k: int = 8
    radius: float = 0.5
    min_neighbours: int = 4
    cap: float = 0.5
    chunk_m: float = 10.0
    same_side: bool = False


@dataclass(frozen=True)
class Consistency:
    """``median_m`` / ``mean_m`` / ``p90_m``: point-to-line distance (capped) over the endpoints that
    found earlier neighbours (``points``); ``share``: those points over all revisit endpoints
    (every endpoint of a scan with some scan ``gap_m`` earlier)."""

    median_m: float
    mean_m: float
    p90_m: float
    points: int
    share: float

    def as_dict(self) -> dict:
        """The figures in mm (rounded to 0.1 mm; ``None`` for a score without revisits)."""
        def mm(v):
            return None if not np.isfinite(v) else round(1000 * v, 1)
        return {"mean_mm": mm(self.mean_m), "median_mm": mm(self.median_m), "p90_mm": mm(self.p90_m),
                "points": self.points, "share": round(self.share, 4)}


def scan_endpoints(poses, scans, config: ConsistencyConfig = ConsistencyConfig()) -> list[np.ndarray]:
    """Per scan, its endpoints ``(N, 4)`` in the frame of ``poses`` (one a ``voxel`` cell): ``x, y``
    and the unit vector from the endpoint back to the laser."""
    c = config
    out = []
    for (x, y, th), (r, a) in zip(np.asarray(poses, np.float64).reshape(-1, 3), scans):
        r = np.asarray(r, np.float64)
        a = np.asarray(a, np.float64)
        ok = (r > 0.05) & (r < c.max_range) & np.isfinite(r)
        ca, sa = np.cos(a[ok] + th), np.sin(a[ok] + th)
        p = np.stack([x + r[ok] * ca, y + r[ok] * sa, -ca, -sa], 1)
        if len(p):
            _, keep = np.unique(np.floor(p[:, :2] / c.voxel).astype(np.int64), axis=0, return_index=True)
            p = p[np.sort(keep)]
        out.append(p)
    return out


def _check(poses, scans, travel) -> np.ndarray:
    travel = np.asarray(travel, np.float64)
    if len(travel) != len(scans) or len(np.asarray(poses).reshape(-1, 3)) != len(scans):
        raise ValueError(f"need one pose and one travel value per scan: {len(scans)} scans, "
                         f"{len(np.asarray(poses).reshape(-1, 3))} poses, {len(travel)} travel values")
    if np.any(np.diff(travel) < 0):
        raise ValueError("travel must not decrease")
    return travel


def _chunks(poses, scans, travel, c: ConsistencyConfig):
    """Per chunk of ``chunk_m`` travel (from the first scan ``gap_m`` in): ``(first, end, distances,
    revisit_points)``: scans ``first:end``, the capped distances of their endpoints that found
    earlier neighbours, and how many endpoints they have."""
    pts = scan_endpoints(poses, scans, c)
    counts = np.array([len(p) for p in pts])
    allp = np.concatenate(pts) if counts.sum() else np.zeros((0, 4))
    start = np.concatenate([[0], np.cumsum(counts)])
    i = int(np.searchsorted(travel, travel[0] + c.gap_m))
    while i < len(scans):
        j = int(np.searchsorted(travel, travel[i] + c.chunk_m))
        j = max(j, i + 1)
        # earlier endpoints: every scan at least gap_m before the chunk's first scan
        n_old = int(np.searchsorted(travel, travel[i] - c.gap_m, side="right"))
        q = allp[start[i]:start[j]]
        d = np.zeros(0)
        if n_old and len(q):
            tree = cKDTree(allp[:start[n_old], :2])
            dd, idx = tree.query(q[:, :2], k=c.k, distance_upper_bound=c.radius)
            d = _line_distances(q, allp, dd, idx, tree.n, c)
        yield i, j, d, len(q)
        i = j


def _summary(d: np.ndarray, revisit_points: int) -> Consistency:
    if not len(d):
        return Consistency(float("nan"), float("nan"), float("nan"), 0, 0.0)
    return Consistency(float(np.median(d)), float(d.mean()), float(np.percentile(d, 90)), int(len(d)),
                       len(d) / max(revisit_points, 1))


def revisit_consistency(poses, scans, travel, config: ConsistencyConfig = ConsistencyConfig()) -> Consistency:
    """Score ``poses`` (one per scan) on ``scans`` (``(ranges, angles)`` each); ``travel`` the
    cumulative travel (m) of each scan that defines which scans are revisits (take it from one
    trajectory for all the trajectories compared). See the module docstring."""
    travel = _check(poses, scans, travel)
    parts = list(_chunks(poses, scans, travel, config))
    d = np.concatenate([p[2] for p in parts]) if parts else np.zeros(0)
    return _summary(d, sum(p[3] for p in parts))


def revisit_chunks(poses, scans, travel, config: ConsistencyConfig = ConsistencyConfig()) -> list[tuple]:
    """:func:`revisit_consistency` per stretch of ``chunk_m`` travel, to find *where* a trajectory
    fails to line up: ``[(first_scan, end_scan, Consistency)]`` (scans ``first:end``; a chunk whose
    endpoints found no earlier neighbours scores ``nan``). Together the chunks hold the
    whole score's endpoints."""
    travel = _check(poses, scans, travel)
    return [(i, j, _summary(d, n)) for i, j, d, n in _chunks(poses, scans, travel, config)]


def _line_distances(q, allp, d, idx, n, c: ConsistencyConfig) -> np.ndarray:
    """Point-to-line distance of each query point (rows of ``x, y, view``) to the principal line of
    its neighbours (rows with fewer than ``min_neighbours`` dropped), capped at ``cap``; with
    ``same_side`` the line is fitted again to the neighbours seen from the query's side of it."""
    ok = np.isfinite(d)
    use = ok.sum(1) >= c.min_neighbours
    q, ok, idx = q[use], ok[use], np.where(ok[use], idx[use], 0)
    nb = allp[np.minimum(idx, n - 1)]                       # (M, k, 4)
    if c.same_side:
        mu, normal = _principal_line(nb[..., :2], ok)
        side = np.sign((q[:, 2:] * normal).sum(1))
        ok &= np.sign((nb[..., 2:] * normal[:, None, :]).sum(-1)) == side[:, None]
        use = ok.sum(1) >= c.min_neighbours
        q, ok, nb = q[use], ok[use], nb[use]
    mu, normal = _principal_line(nb[..., :2], ok)
    dist = np.abs(((q[:, :2] - mu) * normal).sum(1))
    return np.minimum(dist, c.cap)


def _principal_line(nb, ok) -> tuple[np.ndarray, np.ndarray]:
    """Centroid ``(M, 2)`` and unit normal ``(M, 2)`` of the principal line of each row's points
    ``nb`` ``(M, k, 2)`` where ``ok`` ``(M, k)``."""
    w = ok[..., None].astype(np.float64)
    cnt = w.sum(1)
    mu = (nb * w).sum(1) / cnt
    r = (nb - mu[:, None, :]) * w
    sxx, syy, sxy = (r[..., 0] ** 2).sum(1), (r[..., 1] ** 2).sum(1), (r[..., 0] * r[..., 1]).sum(1)
    ang = 0.5 * np.arctan2(2 * sxy, sxx - syy)               # direction of the principal axis
    return mu, np.stack([-np.sin(ang), np.cos(ang)], 1)


class LogRevisits:
    """A :class:`pslam.io.carmen.CarmenLog`'s scans matched with its reference, a
    :class:`pslam.io.tum.Trajectory` of the same log, as :func:`pslam.eval.metrics.match_poses`
    does (by time, or by order on logs without a usable clock); the revisit pairs come from the
    reference's travel, the same for every trajectory scored. :attr:`reference` is the
    reference's own score (computed once, on first use)."""

    def __init__(self, log, ref, config: ConsistencyConfig = ConsistencyConfig()):
        from pslam.eval.metrics import match_poses

        self.config = config
        ts = log.scan_timestamps()
        ie, ir, _ = match_poses(ts, ref.timestamps)
        self.scan_index, self.timestamps = ie, ts[ie]      # the matched scans and their time stamps
        self.ref_poses = ref.poses[ir]
        self.scans = [(log.scans[i].ranges, log.scans[i].angles) for i in ie]
        self.travel = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.ref_poses[:, :2], axis=0).T))])
        self._reference = None

    @property
    def reference(self) -> Consistency:
        if self._reference is None:
            self._reference = revisit_consistency(self.ref_poses, self.scans, self.travel, self.config)
        return self._reference

    def score(self, t_est, est, name: str = "estimate") -> Consistency:
        """:func:`revisit_consistency` of the trajectory ``(t_est, est)``, which must have a pose
        for every matched scan (``ValueError`` naming it if not)."""
        return revisit_consistency(self._matched(t_est, est, name), self.scans, self.travel, self.config)

    def chunks(self, t_est, est, name: str = "estimate") -> list[tuple]:
        """:func:`revisit_chunks` of the trajectory and of the reference, side by side:
        ``[(first_scan, last_scan, (x, y) of the reference there, estimate, reference)]``, scan
        numbers of the log (``first`` to ``last`` inclusive), two :class:`Consistency` each."""
        est_c = revisit_chunks(self._matched(t_est, est, name), self.scans, self.travel, self.config)
        ref_c = revisit_chunks(self.ref_poses, self.scans, self.travel, self.config)
        return [(int(self.scan_index[i]), int(self.scan_index[j - 1]), tuple(self.ref_poses[i, :2]), e, r)
                for (i, j, e), (_, _, r) in zip(est_c, ref_c)]

    def _matched(self, t_est, est, name: str) -> np.ndarray:
        from pslam.eval.metrics import match_poses

        je, js, _ = match_poses(t_est, self.timestamps)
        if len(je) != len(self.timestamps):
            raise ValueError(f"{name}: poses for {len(je)} of the {len(self.timestamps)} scans matched "
                             f"with the reference")
        P = np.empty_like(self.ref_poses)
        P[js] = np.asarray(est, np.float64).reshape(-1, 3)[je]
        return P


def score_on_log(log, ref, trajectories: dict, config: ConsistencyConfig = ConsistencyConfig()) -> dict:
    """:func:`revisit_consistency` of the reference (``"reference"``) and of each ``name ->
    (timestamps, poses)`` in ``trajectories`` on a log's scans (:class:`LogRevisits`)."""
    lr = LogRevisits(log, ref, config)
    return {"reference": lr.reference, **{name: lr.score(t, p, name) for name, (t, p) in trajectories.items()}}
