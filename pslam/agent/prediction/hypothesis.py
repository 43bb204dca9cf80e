"""The hypotheses layer: predicted structure beside the occupancy grid, and its verification (step 4).

A hypothesis ``h_k`` is a set of unknown cells with a predicted state (``1`` occupied, ``0`` free),
copied from a reference region by a rigid transform, with its similarity Ψ; ``H_k = {H_{k-1}, h_k}``
(Chang et al., IEEE T-RO 2007). The :class:`HypothesisLayer` holds them on the prediction raster:

* it **never overwrites observed cells**: :meth:`HypothesisLayer.add` only takes cells that are
  unknown in the map at that time and not yet claimed by another live hypothesis (first come, first
  kept), and :meth:`HypothesisLayer.view` shows a prediction only where the map is still unknown;
* :meth:`HypothesisLayer.verify` compares each live hypothesis with the map as the robot observes
  its cells. A predicted cell *agrees* with the map when

  - predicted occupied: the map has an occupied cell within ``tolerance`` cells (a wall seen one
    cell off is the same wall);
  - predicted free: the map cell is free, or it is occupied within ``tolerance`` cells of a
    predicted-occupied cell (the same wall, shifted);

  per class (predicted occupied / predicted free), with ``n_obs`` of its cells of that class
  observed and ``n_agree`` agreeing, a hypothesis is **retired** when, for either class,
  ``n_obs >= max(min_observed_class, retire_observed_frac · n_class)`` and
  ``n_agree < retire_agreement · n_obs`` (its cells leave the layer) — walls are judged on their own,
  so a wall predicted in the wrong place is not outvoted by the free floor around it; it is
  **confirmed** when ``confirm_observed_frac`` of all its cells are observed and each class with at
  least ``min_observed_class`` observed cells agrees at ``confirm_agreement`` or better.

Cells are ``(row, col)`` of the prediction raster (:class:`~pslam.core.geometry.GridSpec` order).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pslam.agent.prediction.layer_ops import agreement_at, prune_cells
from pslam.agent.prediction.registration import RigidTransform
from pslam.core.tristate import FREE, OCCUPIED, check_tristate

ACTIVE, CONFIRMED, RETIRED = "active", "confirmed", "retired"


@dataclass(frozen=True)
class VerificationConfig:
    """Thresholds of :meth:`HypothesisLayer.verify` (fractions in [0, 1], cells)."""

    tolerance: int = 1
    min_observed: int = 30
    min_observed_class: int = 10
    retire_observed_frac: float = 0.1
    retire_agreement: float = 0.75
    confirm_observed_frac: float = 0.5
    confirm_agreement: float = 0.9
    min_cells: int = 20
    grazing_guard: bool = False

    def __post_init__(self):
        for name in ("retire_observed_frac", "retire_agreement", "confirm_observed_frac", "confirm_agreement"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"VerificationConfig.{name} must be in [0, 1], got {v!r}")
        if self.tolerance < 0 or self.min_observed < 1 or self.min_cells < 1 or self.min_observed_class < 1:
            raise ValueError("VerificationConfig: tolerance must be >= 0, min_observed, min_observed_class "
                             "and min_cells >= 1")


@dataclass
class Hypothesis:
    """One predicted region.

    ``rows``, ``cols``: its cells (int32); ``states``: predicted state per cell (int8, 1/0);
    ``psi``: Ψ of the registration that produced it; ``transform``: Γ (target → reference cell
    coordinates); ``window``: the target window ``(r0, c0, h, w)``; ``source_centre``: Γ(window
    centre), the centre of the reference region (cell coordinates ``(x, y)``); ``created``: step
    (scan index) of creation; ``status``: active / confirmed / retired; ``n_observed``,
    ``n_agree``: verification counts over all its cells, ``n_observed_occ``, ``n_agree_occ``: over
    its predicted-occupied cells; ``resolved``: step of confirmation / retirement.

    Provenance (set by the predictor, not used by the layer): ``chained``: the target window or the
    copied reference used predicted cells (a hypothesis extending hypotheses, see
    :class:`~pslam.agent.prediction.config.PredictorConfig` ``chain``); ``target``: the frontier
    target cell ``(row, col)``; ``frontier_cells``: that frontier cluster's size; ``counts``: the
    registration's :data:`~pslam.agent.prediction.similarity.COUNT_FIELDS` counts of the accepted
    transform. ``yields``: a fallback (corridor continuation) whose cells a later hypothesis added
    with ``take_yielding`` may take over (:meth:`HypothesisLayer.add`).
    """

    id: int
    rows: np.ndarray
    cols: np.ndarray
    states: np.ndarray
    psi: float
    transform: RigidTransform
    window: tuple
    source_centre: tuple
    created: int = 0
    status: str = ACTIVE
    n_observed: int = 0
    n_agree: int = 0
    n_observed_occ: int = 0
    n_agree_occ: int = 0
    resolved: int | None = None
    chained: bool = False
    target: tuple[int, int] | None = None
    frontier_cells: int = 0
    counts: tuple[int, ...] = ()
    yields: bool = False

    @property
    def n_cells(self) -> int:
        return len(self.rows)

    @property
    def agreement(self) -> float:
        return self.n_agree / self.n_observed if self.n_observed else float("nan")

    def summary(self) -> dict:
        return {"id": self.id, "psi": round(self.psi, 4), "cells": self.n_cells,
                "occupied_cells": int((self.states == 1).sum()), "status": self.status,
                "created": self.created, "resolved": self.resolved, "observed": self.n_observed,
                "agree": self.n_agree, "observed_occupied": self.n_observed_occ,
                "agree_occupied": self.n_agree_occ, "window": [int(v) for v in self.window],
                "source_centre_cells": [round(float(v), 2) for v in self.source_centre],
                "transform": self.transform.as_dict()}


class HypothesisLayer:
    """Predicted cells on a raster of ``shape``, owned by :class:`Hypothesis` objects."""

    def __init__(self, shape, config: VerificationConfig | None = None):
        self.shape = tuple(int(v) for v in shape)
        self.config = config or VerificationConfig()
        self.state = np.full(self.shape, -1, np.int8)     # predicted state, -1 = none
        self.owner = np.full(self.shape, -1, np.int32)    # hypothesis id, -1 = none
        self.hypotheses: list[Hypothesis] = []

    # ------------------------------------------------------------------ content
    def add(self, tri, rows, cols, states, psi: float, transform: RigidTransform, window,
            source_centre, step: int = 0, *, chained: bool = False, target=None, frontier_cells: int = 0,
            counts=(), yields: bool = False, take_yielding: bool = False,
            min_cells: int | None = None) -> Hypothesis | None:
        """Add ``h_k`` with the given cells; cells observed in ``tri`` or owned by a live hypothesis
        are dropped, except, with ``take_yielding``, cells of a hypothesis that ``yields`` (they
        change owner; the old hypothesis keeps its other cells). Returns the hypothesis, or None
        if fewer than ``min_cells`` cells remain (default: the config's). ``chained`` / ``target`` /
        ``frontier_cells`` / ``counts``: provenance (:class:`Hypothesis`)."""
        tri = check_tristate(tri, "map", self.shape)
        rows = np.asarray(rows, np.int64).ravel()
        cols = np.asarray(cols, np.int64).ravel()
        states = np.asarray(states, np.int8).ravel()
        if not (len(rows) == len(cols) == len(states)):
            raise ValueError("rows, cols and states must have the same length")
        if len(states) and not np.isin(states, (0, 1)).all():
            raise ValueError("predicted states must be 0 (free) or 1 (occupied)")
        H, W = self.shape
        ok = (rows >= 0) & (rows < H) & (cols >= 0) & (cols < W)
        rows, cols, states = rows[ok], cols[ok], states[ok]
        own = self.owner[rows, cols]
        open_cells = own < 0
        if take_yielding:
            open_cells |= self._yield_flags()[own]
        keep = (tri[rows, cols] < 0) & open_cells
        rows, cols, states = rows[keep], cols[keep], states[keep]
        if len(rows) < (self.config.min_cells if min_cells is None else max(1, int(min_cells))):
            return None
        h = Hypothesis(len(self.hypotheses), rows.astype(np.int32), cols.astype(np.int32), states,
                       float(psi), transform, tuple(int(v) for v in window),
                       tuple(float(v) for v in source_centre), int(step), chained=bool(chained),
                       target=None if target is None else (int(target[0]), int(target[1])),
                       frontier_cells=int(frontier_cells), counts=tuple(int(v) for v in counts),
                       yields=bool(yields))
        self.hypotheses.append(h)
        self.state[rows, cols] = states
        self.owner[rows, cols] = h.id
        return h

    def _yield_flags(self) -> np.ndarray:
        """Per hypothesis id whether it ``yields``; index -1 (no owner) reads False."""
        return np.array([h.yields for h in self.hypotheses] + [False], bool)

    def yielding_mask(self) -> np.ndarray:
        """Cells owned by a hypothesis that ``yields`` (bool raster)."""
        return self._yield_flags()[self.owner]

    def view(self, tri) -> np.ndarray:
        """The map with predictions in its unknown cells (int8 tri-state); observed cells unchanged."""
        tri = check_tristate(tri, "map", self.shape)
        out = tri.astype(np.int8, copy=True)
        m = (tri < 0) & (self.state >= 0)
        out[m] = self.state[m]
        return out

    def predicted_mask(self, tri) -> np.ndarray:
        """Cells unknown in ``tri`` that carry a live prediction."""
        tri = check_tristate(tri, "map", self.shape)
        return (tri < 0) & (self.state >= 0)

    def live(self) -> list[Hypothesis]:
        return [h for h in self.hypotheses if h.status != RETIRED]

    # ------------------------------------------------------------------ verification
    def agreement_masks(self, tri) -> tuple[np.ndarray, np.ndarray]:
        """``(observed, agrees)`` bool rasters for every layer cell, with the rules of the module
        docstring (``agrees`` is only meaningful where ``observed``).

        With ``grazing_guard``, a predicted-occupied cell the map shows *free* counts as observed
        only when no unknown cell lies within ``tolerance`` cells of it: free evidence against a
        wall needs the space behind it seen. A wall ahead seen at a grazing angle is freed along
        its face (and, off by a fraction of a cell, along itself) before a beam hits it, while the
        space behind it stays unknown. Measured (``python benchmarks/retired_hypotheses.py``, known
        poses): with a 4 m lidar the guard cuts the retirements of hypotheses >= 85 % right from
        12 to 1 (office), 3 to 3, 10 to 3, 7 to 4 (generated seeds 0-2), but wrong walls next to
        unexplored space stand longer: predicted-occupied precision 91.6 -> 89.4 % (office), 75.7 ->
        70.8 and 76.1 -> 65.3 % (seeds 1, 2); with the default 80 m lidar the pooled precision on
        generated offices 0-4 drops from 87.6 to 86.8 % (``pslam eval hitrate --worlds
        office,gen:0-4``), so it is off by default.
        """
        tri = check_tristate(tri, "map", self.shape)
        tol = int(self.config.tolerance)
        occ = (tri == OCCUPIED).astype(np.uint8)
        pocc = (self.state == OCCUPIED).astype(np.uint8)
        if tol > 0:
            k = np.ones((2 * tol + 1, 2 * tol + 1), np.uint8)
            occ_near = cv2.dilate(occ, k).astype(bool)
            pocc_near = cv2.dilate(pocc, k).astype(bool)
        else:
            occ_near, pocc_near = occ.astype(bool), pocc.astype(bool)
        observed = tri >= 0
        if self.config.grazing_guard:
            k_unknown = np.ones((2 * tol + 1, 2 * tol + 1), np.uint8)
            unknown_near = cv2.dilate((tri < 0).astype(np.uint8), k_unknown).astype(bool)
            observed &= ~((self.state == OCCUPIED) & (tri == FREE) & unknown_near)
        agrees = np.where(self.state == OCCUPIED, occ_near,
                          (tri == FREE) | ((tri == OCCUPIED) & pocc_near))
        return observed, agrees

    def verify(self, tri, step: int = 0) -> tuple[list[int], list[int]]:
        """Update the counts of every active hypothesis; confirm / retire (module docstring).

        Returns ``(confirmed_ids, retired_ids)`` of this call.
        """
        tri = check_tristate(tri, "map", self.shape)
        config = self.config
        act = [h for h in self.hypotheses if h.status == ACTIVE]
        if not act:
            return [], []
        rows = np.concatenate([h.rows for h in act])
        cols = np.concatenate([h.cols for h in act])
        idx = np.repeat(np.arange(len(act)), [h.n_cells for h in act])
        ids = np.repeat(np.array([h.id for h in act]), [h.n_cells for h in act])
        held = self.owner[rows, cols] == ids          # cells pruned from the layer no longer count
        # agreement_masks evaluated at the hypotheses' cells only
        observed, agrees = agreement_at(np.ascontiguousarray(tri, np.int8), self.state, rows, cols,
                                        int(config.tolerance), bool(config.grazing_guard))
        obs = observed & held
        agr = obs & agrees
        is_occ = (np.concatenate([h.states for h in act]) == 1) & held
        nb = len(act)
        n_obs = np.bincount(idx, weights=obs, minlength=nb).astype(np.int64)
        n_agr = np.bincount(idx, weights=agr, minlength=nb).astype(np.int64)
        n_obs_o = np.bincount(idx, weights=obs & is_occ, minlength=nb).astype(np.int64)
        n_agr_o = np.bincount(idx, weights=agr & is_occ, minlength=nb).astype(np.int64)
        n_occ = np.bincount(idx, weights=is_occ, minlength=nb).astype(np.int64)
        confirmed, retired = [], []
        for k, h in enumerate(act):   # loop over hypotheses, not cells
            h.n_observed, h.n_agree = int(n_obs[k]), int(n_agr[k])
            h.n_observed_occ, h.n_agree_occ = int(n_obs_o[k]), int(n_agr_o[k])
            bad = good = False
            classes = ((n_obs_o[k], n_agr_o[k], n_occ[k]),
                       (n_obs[k] - n_obs_o[k], n_agr[k] - n_agr_o[k], h.n_cells - n_occ[k]))
            judged = 0
            ok = True
            for no, na, n in classes:
                enough = no >= max(config.min_observed_class, config.retire_observed_frac * n)
                if enough and na < config.retire_agreement * no:
                    bad = True
                if no >= config.min_observed_class:
                    judged += 1
                    ok &= na >= config.confirm_agreement * no
            good = judged > 0 and ok and n_obs[k] >= max(config.min_observed, config.confirm_observed_frac * h.n_cells)
            if bad and n_obs[k] >= config.min_observed:
                self.retire(h, step)
                retired.append(h.id)
            elif good:
                h.status, h.resolved = CONFIRMED, int(step)
                confirmed.append(h.id)
        return confirmed, retired

    def prune_disconnected(self, tri, wall_cells: int = 2) -> int:
        """Drop predictions cut off from the observed free space; returns the cells dropped.

        Passable = observed free, or unknown and predicted free. Predicted-free cells in a
        4-connected passable component with no observed-free cell (e.g. a room predicted beyond a
        wall the robot has since seen to be closed) leave the layer, and so do predicted-occupied
        unknown cells farther than ``wall_cells`` (8-neighbour steps through predicted walls) from
        the remaining passable space.
        """
        tri = check_tristate(tri, "map", self.shape)
        # flood fills over the layer's cells (layer_ops.prune_cells), not components of the raster
        drop = prune_cells(np.ascontiguousarray(tri, np.int8), self.state, int(wall_cells))
        self.state.flat[drop] = -1
        self.owner.flat[drop] = -1
        return len(drop)

    def prune_beyond(self, tri, barrier, wall_cells: int = 2) -> int:
        """:meth:`prune_disconnected` with the ``barrier`` cells (bool raster: the building outline's
        gaps, :func:`~pslam.agent.prediction.outline.gap_barriers`) as walls: predictions reached
        from the observed free space only through a barrier leave the layer, and so does predicted
        floor on the barrier itself (a predicted wall there is kept: it is the gap's wall). Returns
        the cells dropped."""
        tri = check_tristate(tri, "map", self.shape)
        barrier = np.asarray(barrier, bool) & (self.state != 1)   # a predicted wall in the gap is the wall: kept
        walled = np.ascontiguousarray(np.where(barrier, 1, tri), np.int8)
        # prune_cells sees the barrier cells as observed, so the two index sets are disjoint
        drop = np.concatenate([prune_cells(walled, self.state, int(wall_cells)),
                               np.flatnonzero(barrier & (tri < 0) & (self.state == 0))])
        self.state.flat[drop] = -1
        self.owner.flat[drop] = -1
        return len(drop)

    def retire(self, h: Hypothesis, step: int = 0) -> None:
        """Mark ``h`` retired and remove its cells from the layer."""
        mine = self.owner[h.rows, h.cols] == h.id
        r, c = h.rows[mine], h.cols[mine]
        self.state[r, c] = -1
        self.owner[r, c] = -1
        h.status, h.resolved = RETIRED, int(step)

    # ------------------------------------------------------------------ stats
    def counts(self) -> dict:
        """Hypotheses by status."""
        out = {ACTIVE: 0, CONFIRMED: 0, RETIRED: 0}
        for h in self.hypotheses:
            out[h.status] += 1
        return out
