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
        self._buf: np.ndarray | None = None         # the same, kept while no cell applies
        self.active_cells = 0
        c = self.config
        # beyond this distance (m) z_hit·exp(-d²/2σ²) < ulp(z_rand)/4: p rounds to z_rand exactly
        tiny = float(np.spacing(c.z_rand)) / 4
        self.reach_m = c.sigma * float(np.sqrt(2 * np.log(c.z_hit / tiny))) if c.z_hit > tiny else 0.0

    def update(self, predicted: np.ndarray, observed: np.ndarray, spec: GridSpec) -> None:
        """``predicted``: int8 predicted state per cell (1/0, -1 none); ``observed``: the best map
        at the same raster (int8 1/0/-1)."""
        predicted = np.asarray(predicted)
        applies = (np.asarray(observed) < 0) & (predicted >= 0)
        self.update_combined(np.where(applies, predicted, -1).astype(np.int8), spec)

    def update_combined(self, predicted: np.ndarray, spec: GridSpec, region=None) -> None:
        """As :meth:`update`, from the predicted states of the *unknown* cells (-1 elsewhere: the
        combined map's prediction layer). ``region``: ``(rows, cols)`` slices outside which
        ``predicted`` is that of the previous call; then only the cells within :attr:`reach_m` of it
        are recomputed (a distance transform of a window ``reach_m`` wider still: a cell whose
        nearest predicted wall is within ``reach_m`` finds it there, and one farther gets
        ``log z_rand`` either way), with the result of the full recomputation."""
        predicted = np.asarray(predicted)
        if region is None or self._buf is None or self.spec != spec or self._buf.shape != predicted.shape:
            self.spec = spec
            self._buf = self._log_p_of(predicted, spec)
            self.active_cells = int(np.count_nonzero(predicted >= 0))
        else:
            H, W = predicted.shape
            m = int(np.ceil(self.reach_m / spec.resolution)) + 2
            (r0, r1, _), (c0, c1, _) = (sl.indices(n) for sl, n in zip(region, (H, W)))
            if r1 <= r0 or c1 <= c0:
                return
            r0, r1, c0, c1 = max(0, r0 - m), min(H, r1 + m), max(0, c0 - m), min(W, c1 + m)
            i0, i1, j0, j1 = max(0, r0 - m), min(H, r1 + m), max(0, c0 - m), min(W, c1 + m)
            lp = self._log_p_of(predicted[i0:i1, j0:j1], spec)[r0 - i0:r1 - i0, c0 - j0:c1 - j0]
            old = self._buf[r0:r1, c0:c1]
            self.active_cells += int(np.count_nonzero(~np.isnan(lp))) - int(np.count_nonzero(~np.isnan(old)))
            old[...] = lp
        self._log_p = self._buf if self.active_cells else None

    def _log_p_of(self, predicted: np.ndarray, spec: GridSpec) -> np.ndarray:
        """log p per cell of a raster of predicted states (nan where none)."""
        c = self.config
        applies = predicted >= 0
        walls = predicted == 1
        log_p = np.full(predicted.shape, np.nan)
        rows = np.flatnonzero(applies.any(axis=1))
        if not len(rows):
            return log_p
        # every wall lies in the cells' bounding box, and so does a shortest chamfer path between
        # two cells in it: the distance transform of that box is the whole raster's there
        cols = np.flatnonzero(applies.any(axis=0))
        box = slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)
        a = applies[box]
        d = cv2.distanceTransform((~walls[box]).astype(np.uint8), cv2.DIST_L2, 5)[a].astype(np.float64)
        d *= spec.resolution
        log_p[box][a] = np.log(c.z_hit * np.exp(-0.5 * (d / c.sigma) ** 2) + c.z_rand)
        return log_p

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
