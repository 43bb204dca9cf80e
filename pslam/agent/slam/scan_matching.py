"""Scan-to-map matching: the proposal refinement of GMapping's improved proposal.

GMapping (Grisetti et al., 2007) draws each particle's pose not from the motion model alone but
from ``p(x | m, z, x', u)``: the motion-model sample ``x'`` is refined by matching the scan against
the particle's own map, and the proposal is a Gaussian around the match. Here the match is a
Levenberg-Marquardt minimisation of

    E(x) = sum_i (1 - F(T_x z_i))^2

over the likelihood field ``F`` of :mod:`pslam.agent.slam.measurement_model` (bilinearly interpolated,
so the match is sub-cell; Hector-SLAM's formulation on a likelihood field instead of the raw
occupancy). ``J^T J`` at the optimum gives the curvature used for the proposal's covariance. When the
motion-model sample lands outside the field's basin (few endpoints near obstacles after LM), a
small correlative grid search around the sample (the map-correlation idea of Probabilistic
Robotics, sec. 6.5, over shifts and rotations, scored with the log-likelihood) restarts LM from the
best cell.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pslam.agent.slam.field_kernels import grid_search, lm_match, lm_match_many  # noqa: F401 (re-exported)


@dataclass(frozen=True)
class MatcherConfig:
    """``max_iterations`` of LM, which also stops at a step below ``xy_tolerance`` m (half that in
    rad) or a relative cost decrease below ``relative_tolerance``; ``min_good_fraction``: below
    this fraction of endpoints with field > 0.3 after LM, run the grid search over ``search_xy``
    (m, half-width, step ``search_xy_step``) and ``search_theta`` (rad, half-width, step
    ``search_theta_step``) and restart LM."""

    max_iterations: int = 10
    xy_tolerance: float = 1e-3
    relative_tolerance: float = 1e-3
    min_good_fraction: float = 0.3
    search_xy: float = 0.15
    search_xy_step: float = 0.05
    search_theta: float = 0.06
    search_theta_step: float = 0.02
    search_beam_step: int = 3
    theta_starts: tuple[float, ...] = (0.0,)


@dataclass
class MatchResult:
    """``pose`` of the optimum, its total ``cost``, the fraction of endpoints near obstacles,
    the Gauss-Newton ``hessian`` of the cost (inverse = proposal covariance) and whether the grid
    search ran."""

    pose: np.ndarray
    cost: float
    good_fraction: float
    hessian: np.ndarray
    searched: bool


_NO_PRIOR = np.zeros((3, 3))


class ScanMatcher:
    """Matches scan endpoints against an :class:`~pslam.agent.slam.occupancy_grid.OccupancyGrid`."""

    def __init__(self, config: MatcherConfig | None = None, z_hit: float = 0.95, z_rand: float = 0.05):
        self.config = config or MatcherConfig()
        self.z_hit, self.z_rand = z_hit, z_rand

    def match(self, grid, pose, points: np.ndarray, prior_mean=None, prior_information=None,
              scan_weight: float = 1.0) -> MatchResult:
        """Match from ``pose``. With a prior (mean ``(3,)`` and information matrix ``(3, 3)``, e.g.
        the odometry prediction and the inverse of the motion model's covariance) the optimum is
        the mode of ``p(z | x, m) p(x | x', u)``, the improved proposal's target."""
        s = grid.store
        config = self.config
        table = grid.table
        inv_peak = 1.0 / s.field_line_peak
        H = np.zeros((3, 3))
        x, y, th = (float(v) for v in pose)
        if prior_information is None:
            mu = np.array([x, y, th])
            P = _NO_PRIOR
        else:
            mu = np.asarray(prior_mean, np.float64)
            P = np.ascontiguousarray(prior_information, np.float64)
        n = max(len(points), 1)
        w = float(scan_weight)
        rx, ry, rth, cost, ng, _ = lm_match(table, s.pool_f, s.shift, s.origin_x, s.origin_y,
                                            s.resolution, inv_peak, points, x, y, th,
                                            config.max_iterations, w, mu, P, H, config.xy_tolerance,
                                            config.relative_tolerance)
        for dth in config.theta_starts:
            if dth == 0.0:
                continue
            H2 = np.zeros((3, 3))
            r2 = lm_match(table, s.pool_f, s.shift, s.origin_x, s.origin_y, s.resolution,
                          inv_peak, points, x, y, th + dth, config.max_iterations, w, mu, P, H2,
                          config.xy_tolerance, config.relative_tolerance)
            if r2[3] < cost:
                rx, ry, rth, cost, ng, _ = r2
                H = H2
        searched = ng < config.min_good_fraction * n and config.search_xy > 0
        if searched:
            rx, ry, rth, cost, ng, H = self._search_restart(grid, points, (x, y, th), mu, P, w,
                                                            (rx, ry, rth, cost, ng, H))
        return MatchResult(np.array([rx, ry, rth]), float(cost), ng / n, H, searched)

    def _search_restart(self, grid, points, start, mu, P, w, best):
        """The grid search around ``start`` and LM from its best cell; ``best`` ``(x, y, th, cost,
        n_good, H)`` replaced when that ends at a lower cost."""
        s, config = grid.store, self.config
        table, inv_peak = grid.table, 1.0 / s.field_line_peak
        sub = np.ascontiguousarray(points[::max(1, config.search_beam_step)])
        gx, gy, gth = grid_search(table, s.pool_f, s.shift, s.origin_x, s.origin_y,
                                  s.resolution, inv_peak, sub, *start, config.search_xy,
                                  config.search_xy_step, config.search_theta, config.search_theta_step,
                                  self.z_hit, self.z_rand)
        H2 = np.zeros((3, 3))
        r2 = lm_match(table, s.pool_f, s.shift, s.origin_x, s.origin_y, s.resolution,
                      inv_peak, points, gx, gy, gth, config.max_iterations, w, mu, P, H2,
                      config.xy_tolerance, config.relative_tolerance)
        return (*r2[:5], H2) if r2[3] < best[3] else best

    def match_many(self, grids, poses, points: np.ndarray, prior_means, prior_informations,
                   scan_weight: float = 1.0) -> list[MatchResult]:
        """:meth:`match` of one scan against each of ``grids`` (one store) from ``poses[i]``
        ``(n, 3)`` with prior ``prior_means[i]`` / ``prior_informations[i]`` ``(n, 3, 3)``: the
        same results, the LM runs in one kernel call (the grid search, where it is due, per grid)."""
        config = self.config
        if any(d != 0.0 for d in config.theta_starts) or not len(grids):
            return [self.match(g, p, points, m, i, scan_weight)
                    for g, p, m, i in zip(grids, poses, prior_means, prior_informations)]
        s = grids[0].store
        starts = np.ascontiguousarray(poses, np.float64).reshape(-1, 3)
        mus = np.ascontiguousarray(prior_means, np.float64).reshape(-1, 3)
        Ps = np.ascontiguousarray(prior_informations, np.float64).reshape(-1, 3, 3)
        H = np.zeros((len(starts), 3, 3))
        w, n = float(scan_weight), max(len(points), 1)
        rows = lm_match_many(np.stack([g.table for g in grids]), s.pool_f, s.shift, s.origin_x, s.origin_y,
                             s.resolution, 1.0 / s.field_line_peak, points, starts, config.max_iterations, w,
                             mus, Ps, H, config.xy_tolerance, config.relative_tolerance)
        out = []
        for i, (rx, ry, rth, cost, ng) in enumerate(rows.tolist()):
            Hi = H[i]
            searched = ng < config.min_good_fraction * n and config.search_xy > 0
            if searched:
                rx, ry, rth, cost, ng, Hi = self._search_restart(grids[i], points, tuple(starts[i].tolist()),
                                                                 mus[i], Ps[i], w, (rx, ry, rth, cost, ng, Hi))
            out.append(MatchResult(np.array([rx, ry, rth]), float(cost), ng / n, Hi, bool(searched)))
        return out
