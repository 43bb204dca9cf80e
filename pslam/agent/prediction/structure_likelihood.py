"""S2, the structure likelihood: P-SLAM's particle weighting by the predicted structure.

In P-SLAM (Chang, Lee, Lu, Hu, IEEE T-RO 2007) the particles are weighted not only by how well a
scan fits the explored map but also by how well it fits the *predicted* structure: the weight
update is ``w_k = w_{k-1} · P(z^e | x, m_{k-1}) · P(z^u | h_k, x)``. Beams whose endpoint lies in
explored space are scored against the map (S1, the likelihood field of
:mod:`pslam.agent.slam.measurement_model`), beams ending in space that only a hypothesis covers are
scored against the hypothesis (S2). We use the same likelihood-field form for S2,

    p(z_i | h, x) = z_hit · exp(-d_i² / 2σ²) + z_rand,

with ``d_i`` the distance (m) from the endpoint (world frame, through the particle's pose) to the
nearest *predicted-occupied* cell, read from a distance transform of the hypothesis raster, and
``log S2 = Σ_{i ∈ z^u} log p(z_i | h, x)``; ``z^u`` = endpoints in cells unknown in the best map
and predicted by a live hypothesis. The filter adds ``weight · likelihood_gain · log S2``
(:attr:`pslam.agent.slam.rbpf.RBPF.weight_hook`).

Simplifications (documented deviations from the paper): the hypotheses are made on the best
particle's map in the world frame and shared by all particles (``H(m^best, x^best, x^n, T_k)``
carried without per-particle re-registration; verification runs on the best map), and S1 is left
on all beams — an endpoint in space every map still holds as unknown adds the same floor
``log z_rand`` to every particle's S1, so removing it would change no weight ratio.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pslam.core.geometry import GridSpec


@dataclass(frozen=True)
class S2Config:
    """``weight``: factor on log S2 (0 = plain RBPF). ``sigma``: m. ``z_hit`` / ``z_rand``: mixture."""

    weight: float = 1.0
    sigma: float = 0.1
    z_hit: float = 0.95
    z_rand: float = 0.05

    def __post_init__(self):
        if not (self.weight >= 0 and self.sigma > 0 and self.z_hit >= 0 and self.z_rand > 0):
            raise ValueError("S2Config: need weight >= 0, sigma > 0, z_hit >= 0, z_rand > 0")


class HypothesisMeasurementModel:
    """S2 on one prediction raster; call :meth:`update` whenever the hypotheses change."""

    def __init__(self, config: S2Config | None = None):
        self.config = config or S2Config()
        self.spec: GridSpec | None = None
        self._log_p: np.ndarray | None = None       # log p per cell where z^u applies, else nan
        self.active_cells = 0

    def update(self, predicted: np.ndarray, observed: np.ndarray, spec: GridSpec) -> None:
        """``predicted``: int8 predicted state per cell (1/0, -1 none); ``observed``: the best map
        at the same raster (int8 1/0/-1)."""
        c = self.config
        predicted = np.asarray(predicted)
        applies = (np.asarray(observed) < 0) & (predicted >= 0)
        self.spec = spec
        self.active_cells = int(applies.sum())
        if not self.active_cells:
            self._log_p = None
            return
        walls = (predicted == 1) & applies
        d = cv2.distanceTransform((~walls).astype(np.uint8), cv2.DIST_L2, 5).astype(np.float64) * spec.resolution
        log_p = np.log(c.z_hit * np.exp(-0.5 * (d / c.sigma) ** 2) + c.z_rand)
        log_p[~applies] = np.nan
        self._log_p = log_p

    def log_likelihood(self, poses: np.ndarray, points_sensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(log S2 per particle (n,), number of z^u endpoints per particle (n,))`` for sensor-frame
        endpoints ``(M, 2)`` seen from each of ``poses`` ``(n, 3)`` (world frame)."""
        poses = np.asarray(poses, np.float64).reshape(-1, 3)
        n = len(poses)
        if self._log_p is None or len(points_sensor) == 0:
            return np.zeros(n), np.zeros(n, np.int64)
        p = np.asarray(points_sensor, np.float64)
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        x = poses[:, :1] + c * p[None, :, 0] - s * p[None, :, 1]
        y = poses[:, 1:2] + s * p[None, :, 0] + c * p[None, :, 1]
        rc = self.spec.world_to_cell(np.stack([x, y], axis=-1))
        inside = self.spec.contains(rc)
        vals = np.full(x.shape, np.nan)
        vals[inside] = self._log_p[rc[..., 0][inside], rc[..., 1][inside]]
        used = np.isfinite(vals)
        return np.where(used, vals, 0.0).sum(axis=1), used.sum(axis=1)
