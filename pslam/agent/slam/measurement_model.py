"""Measurement model: a likelihood field read from each particle's own map.

Instead of map correlation (counting the scan endpoints that land on occupied cells, the
correlation-based measurement model of Probabilistic Robotics, sec. 6.5) we use its smooth
counterpart, the *likelihood field* model of Probabilistic Robotics (sec. 6.4): each beam endpoint
``z_i`` is scored by how close it lands to an obstacle of the map,

    p(z_i | x, m) = z_hit * F(T_x z_i) + z_rand,

where ``F`` is the particle's likelihood field (see :mod:`pslam.agent.slam.occupancy_grid`: a sum of
Gaussian kernels, sigma = ``GridConfig.field_sigma``, around occupied cells, normalised so that a
straight wall sums to 1, read with cubic-convolution interpolation and saturated as ``1 - exp(-sum)``). ``F`` is a
monotone proxy of ``exp(-d^2 / 2 sigma^2)`` for the endpoint-to-obstacle distance ``d``. Beams with
no return, beyond ``max_match_range`` or shorter than ``min_range`` are not scored. The scan
log-likelihood is ``sum_i log p(z_i | x, m)``; consecutive beams are far from independent, which the
filter compensates for with ``RBPFConfig.likelihood_gain`` (as GMapping's ``ogain``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pslam.agent.slam.field_kernels import (  # noqa: F401 (re-exported)
    evaluate_scan,
    scan_log_likelihood,
    scan_log_likelihood_many,
)


@dataclass(frozen=True)
class MeasurementConfig:
    """Which beams are scored and how: ``beam_step`` keeps every k-th beam; ``z_hit``/``z_rand``
    mix the field with a uniform floor; beams in ``[min_range, max_match_range)`` are used."""

    z_hit: float = 0.95
    z_rand: float = 0.05
    min_range: float = 0.1
    max_match_range: float = 15.0
    beam_step: int = 1


def scan_points(ranges, angles, max_range: float, config: MeasurementConfig) -> np.ndarray:
    """Sensor-frame endpoints ``(K, 2)`` float64 of the beams the measurement model scores."""
    r = np.asarray(ranges, np.float64)[::max(1, config.beam_step)]
    a = np.asarray(angles, np.float64)[::max(1, config.beam_step)]
    ok = (r >= config.min_range) & (r < max_range) & (r < config.max_match_range) & np.isfinite(r)
    r, a = r[ok], a[ok]
    return np.ascontiguousarray(np.stack([r * np.cos(a), r * np.sin(a)], axis=1))


class LikelihoodField:
    """Scores scans against one :class:`~pslam.agent.slam.occupancy_grid.OccupancyGrid`."""

    def __init__(self, config: MeasurementConfig | None = None):
        self.config = config or MeasurementConfig()

    def log_likelihood(self, grid, pose, points: np.ndarray) -> tuple[float, int]:
        """``(log p(z | x, m), endpoints near an obstacle)`` of endpoints ``points`` (sensor frame)
        at sensor pose ``pose`` against one grid."""
        ll, good = self.log_likelihood_many([grid], np.asarray(pose, np.float64).reshape(1, 3), points)
        return float(ll[0]), int(good[0])

    def log_likelihood_many(self, grids, poses, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`log_likelihood` of one scan at ``poses[i]`` ``(n, 3)`` against ``grids[i]`` (one
        store): ``(log_likelihoods (n,), endpoints near an obstacle (n,))``, in one kernel call."""
        if not len(grids):
            return np.zeros(0), np.zeros(0)
        s = grids[0].store
        tables = np.stack([g.table for g in grids])
        return scan_log_likelihood_many(tables, s.pool_f, s.shift, s.origin_x, s.origin_y, s.resolution,
                                        1.0 / s.field_line_peak, points,
                                        np.ascontiguousarray(poses, np.float64).reshape(-1, 3),
                                        self.config.z_hit, self.config.z_rand)
