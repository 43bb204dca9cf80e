"""Online calibration of the learned predictor's confidence threshold from the run's own later
observations.

A network trained on generated offices is over-confident in buildings unlike them: its floor is
86-89 % right on intel and freiburg-079 at the validated τ, 95-98 % on edmonton
(docs/learned_predictor.md). The robot can measure this itself, without ground truth: every cell
the network scored while it was unknown is observed sooner or later, and then it is known whether
the cell is of the class the network scored. :class:`ThresholdCalibrator` keeps, per cell of the
prediction raster, the highest probability the network gave the class while the cell was unknown
(the probability at which a threshold would first have predicted it), and, once the cell has been
observed for a few calls, adds it to a histogram of (probability, outcome). The threshold is then
the lowest one whose cells observed so far were at least ``target`` right (at a one-sided 95 %
confidence bound), over at least ``min_support`` of them: a conformal-style choice made on this
building's own evidence (in the spirit of split conformal prediction: Angelopoulos & Bates, "A
gentle introduction to conformal prediction", 2021). Until that much evidence exists, and when no
threshold reaches the target, the calibrator abstains (threshold ``inf``): nothing of the class
is predicted.

Cells are recorded whether or not a hypothesis was made from them, so the evidence does not depend
on the threshold in use. A cell that is never observed (outside the building) is forgotten after
``horizon`` calls, so the cost of a call does not grow with the map.

Frames: ``[row, col]`` cells of the prediction raster; windows ``(r0, c0, h, w)`` as in
:mod:`pslam.agent.prediction.learned`.
"""
from __future__ import annotations

from collections import deque

import numpy as np


class ThresholdCalibrator:
    """Per-building threshold for one class of the network's output (module docstring).

    ``shape``: the prediction raster's; ``value``: the tri-state value of the class (0 free,
    1 occupied); ``target``: the precision to reach, in (0, 1); ``floor``: the lowest threshold
    ever chosen (the validated one); ``min_support``: cells the chosen threshold must rest on;
    ``bins``: resolution of the probability histogram; ``horizon``: calls a recorded cell waits
    to be observed; ``settle``: calls after it is first observed at which its state is taken (a
    cell first seen free at long range is often hit as a wall later: taken at once, the outcomes
    read 1-3 points more free than the final map on freiburg-079 and belgioioso); ``z``: the
    share right must hold at the one-sided lower confidence bound ``share - z sqrt(share (1 -
    share) / n_eff)`` (1.645: 95 %), where ``n_eff`` counts ``cells_per_sample`` neighbouring
    cells as one observation (a wrong prediction is a band of cells along a wall, not lone cells)."""

    def __init__(self, shape, value: int, target: float, floor: float = 0.0, min_support: int = 2000,
                 bins: int = 100, horizon: int = 60, settle: int = 10, z: float = 1.645,
                 cells_per_sample: float = 10.0):
        if not 0.0 < target < 1.0:
            raise ValueError(f"calibration target precision must be in (0, 1), got {target!r}")
        if min_support < 1 or bins < 2 or horizon < 1 or settle < 1:
            raise ValueError("min_support, horizon and settle must be >= 1, bins >= 2")
        self.value, self.target, self.floor = int(value), float(target), float(floor)
        self.min_support, self.bins = int(min_support), int(bins)
        self.z, self.cells_per_sample = float(z), float(cells_per_sample)
        self.best = np.full(int(np.prod(shape)), np.nan, np.float32)   # flat raster: max p while unknown
        self.shape = tuple(shape)
        self.right = np.zeros(self.bins, np.int64)   # observed cells per probability bin: of the class
        self.seen = np.zeros(self.bins, np.int64)    # ... all
        self._pending: deque[np.ndarray] = deque(maxlen=int(horizon))    # recorded, still unknown
        self._settling: deque[np.ndarray] = deque(maxlen=int(settle))    # known, outcome not yet taken

    def record(self, window, p: np.ndarray, unknown: np.ndarray) -> None:
        """The class probabilities ``p`` ``(h, w)`` of a crop at ``window``, at its cells where
        ``unknown`` ``(h, w)`` (bool: unknown in the observed map); cells outside the raster skipped."""
        r0, c0, h, w = (int(v) for v in window)
        rr, cc = np.nonzero(unknown)
        r, c = rr + r0, cc + c0
        ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        if not ok.any():
            return
        flat = r[ok] * self.shape[1] + c[ok]
        pv = p[rr[ok], cc[ok]].astype(np.float32)
        old = self.best[flat]
        fresh = np.isnan(old)
        self.best[flat] = np.where(fresh, pv, np.fmax(old, pv))
        if fresh.any():
            if len(self._pending) == self._pending.maxlen:     # forget the oldest call's cells
                self.best[self._pending.popleft()] = np.nan
            self._pending.append(flat[fresh])

    def observe(self, obs: np.ndarray) -> None:
        """Note the recorded cells that ``obs`` (tri-state raster, the observed map) now knows, and
        move those known for ``settle`` calls into the histogram with their state now."""
        flat_obs = np.asarray(obs).reshape(-1)
        if len(self._settling) == self._settling.maxlen:
            k = self._settling.popleft()
            b = np.minimum((self.best[k] * self.bins).astype(np.int64), self.bins - 1)
            self.seen += np.bincount(b, minlength=self.bins)
            self.right += np.bincount(b[flat_obs[k] == self.value], minlength=self.bins)
            self.best[k] = np.nan
        keep, known_now = [], []
        for idx in self._pending:
            known = flat_obs[idx] >= 0
            known_now.append(idx[known])
            keep.append(idx[~known])
        self._pending.clear()
        self._pending.extend(a for a in keep if len(a))
        self._settling.append(np.concatenate(known_now) if known_now else np.zeros(0, np.int64))

    def threshold(self) -> float:
        """The lowest bin edge ≥ ``floor`` whose cells (probability at or above it) observed so far
        are ≥ ``target`` right at the lower confidence bound, over ≥ ``min_support`` cells; ``inf``
        if there is none."""
        seen = np.cumsum(self.seen[::-1])[::-1]
        right = np.cumsum(self.right[::-1])[::-1]
        edges = np.arange(self.bins) / self.bins
        n = np.maximum(seen, 1)
        share = right / n
        n_eff = np.maximum(seen / self.cells_per_sample, 1.0)
        lower = share - self.z * np.sqrt(share * (1.0 - share) / n_eff)     # one-sided bound (normal approx.)
        ok = (edges >= self.floor - 1e-9) & (seen >= self.min_support) & (lower >= self.target)
        return float(edges[np.argmax(ok)]) if ok.any() else float("inf")

    def precision_at(self, tau: float) -> tuple[float, int]:
        """(share right, cells) of the observed cells whose probability was ≥ ``tau``."""
        b = int(np.clip(np.ceil(tau * self.bins - 1e-9), 0, self.bins))
        n = int(self.seen[b:].sum())
        return (float(self.right[b:].sum()) / n if n else float("nan")), n
