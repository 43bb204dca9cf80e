"""Corridor continuation: a corridor whose mouth is in view goes on straight beyond it.

Registration (:mod:`pslam.agent.prediction.registration`) predicts a space by copying one seen
elsewhere in the map, so it cannot predict a corridor around a corner when no second copy of that
corner has been mapped (the paper's L-corridor: leg 2 is seen only through its mouth until the
robot reaches the corner). This module adds the simplest structural prior of buildings, the one
the issue calls "corridor axes": a wall that runs into unknown space, with a wall end across the
frontier from it at a corridor's width, bounds a corridor that continues along that wall.

At a frontier cluster (cells ``F``, row/col of the prediction raster) with the map's extracted
wall segments (:class:`~pslam.agent.prediction.features.Lines`, cell coordinates ``x = col``,
``y = row``), joined into collinear **chains** (:func:`wall_chains`: a wall broken by doors and
recesses is one chain) at least ``min_wall_m`` long:

1. **guide wall**: a chain end ``E`` (direction ``d`` out of it) whose line the frontier touches
   (within ``near_m`` of it, along the chain or up to ``reach`` = 2 ``max_width_m`` beyond ``E``)
   and meets an unknown cell within ``reach`` beyond ``E`` — the wall runs into unexplored space;
2. **opposite jamb**: on the side ``n`` (⊥ ``d``) holding most of ``F``, the nearest chain end
   within ``near_m`` of ``F`` whose offset across the guide wall's line lies in
   ``[min_width_m, max_width_m]``: that offset is the corridor's width ``w``;
3. **corridor**: the cells whose centres lie at ``E + t d + o n`` with ``t`` from the frontier's
   nearest point (``min (F - E)·d``) to ``length_m`` beyond its farthest (the mouth): free where
   ``0.5 < o < w - 0.5``, and, with ``walls``, occupied where ``o`` is within half a cell of 0 or
   ``w``; only predictable unknown cells, and cut at the first ``t > 0`` where the interior holds
   an observed occupied cell (a wall across ends the corridor). The longest guide wall wins.

Hypotheses from here carry Ψ = 0 (nothing was registered; explorers that trust hypotheses by Ψ do
not trust these) and *yield* to registration, which may later take over their cells
(:meth:`~pslam.agent.prediction.hypothesis.HypothesisLayer.add`, ``take_yielding``). Measured
(``python benchmarks/l_corridor_leg2.py``; ``pslam eval hitrate``) in docs/learned_predictor.md.

Units: cells throughout; :class:`CorridorConfig` converts from metres with the raster's resolution.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from pslam.agent.prediction.features import Lines


@dataclass(frozen=True)
class CorridorConfig:
    """``length_m``: how far beyond the mouth the corridor is predicted (0 = off);
    ``min_width_m`` / ``max_width_m``: the mouth widths that count as a corridor; ``min_wall_m``:
    shortest guide wall; ``near_m``: how close the guide wall's end and the opposite jamb must be to
    the frontier; ``walls``: also predict the corridor's two walls (off: only its floor — the walls
    of a corridor that turns or meets a door are where the prior is wrong)."""

    length_m: float = 0.0
    min_width_m: float = 1.2
    max_width_m: float = 3.5
    min_wall_m: float = 1.0
    near_m: float = 0.3
    walls: bool = False

    def __post_init__(self):
        if not (math.isfinite(self.length_m) and self.length_m >= 0):
            raise ValueError(f"CorridorConfig.length_m must be >= 0, got {self.length_m!r}")
        if not 0 < self.min_width_m <= self.max_width_m:
            raise ValueError("CorridorConfig needs 0 < min_width_m <= max_width_m")
        if not (self.min_wall_m > 0 and self.near_m > 0):
            raise ValueError("CorridorConfig.min_wall_m and near_m must be > 0")


@njit(cache=True)
def _chain_ids(ang, p0, p1, angle_tol, offset_tol):
    """Chain index of each segment (segments sorted longest first): greedy, each chain seeded by the
    longest segment left and taking every segment left within ``angle_tol`` of its direction with
    both end points within ``offset_tol`` of its line."""
    L = ang.shape[0]
    ids = np.full(L, -1, np.int64)
    n_chains = 0
    for k in range(L):
        if ids[k] >= 0:
            continue
        ids[k] = n_chains
        c, s = math.cos(ang[k]), math.sin(ang[k])
        mx, my = 0.5 * (p0[k, 0] + p1[k, 0]), 0.5 * (p0[k, 1] + p1[k, 1])
        for j in range(k + 1, L):
            if ids[j] >= 0:
                continue
            da = abs((ang[j] - ang[k] + np.pi / 2) % np.pi - np.pi / 2)
            if (da <= angle_tol and abs(-(p0[j, 0] - mx) * s + (p0[j, 1] - my) * c) <= offset_tol
                    and abs(-(p1[j, 0] - mx) * s + (p1[j, 1] - my) * c) <= offset_tol):
                ids[j] = n_chains
        n_chains += 1
    return ids


def wall_chains(lines: Lines, angle_tol: float = math.radians(3.0), offset_tol: float = 1.5):
    """Collinear wall segments joined into chains (a wall broken by doors or recesses):
    ``[(point, direction, s_min, s_max, length)]``, ``point + s·direction`` spanning the chain
    (cell coordinates, ``point`` the midpoint of its longest segment), ``length`` the summed
    segment lengths. Greedy, longest segment first (:func:`_chain_ids`)."""
    if len(lines) == 0:
        return []
    order = np.argsort(-lines.length, kind="stable")
    ang = np.ascontiguousarray(lines.angle[order], np.float64)
    p0 = np.ascontiguousarray(lines.p0[order], np.float64)
    p1 = np.ascontiguousarray(lines.p1[order], np.float64)
    ln = lines.length[order]
    ids = _chain_ids(ang, p0, p1, float(angle_tol), float(offset_tol))
    seed = np.unique(ids, return_index=True)[1]             # each chain's longest segment
    d = np.stack([np.cos(ang[seed]), np.sin(ang[seed])], 1)
    m = 0.5 * (p0[seed] + p1[seed])
    s0 = ((p0 - m[ids]) * d[ids]).sum(1)
    s1 = ((p1 - m[ids]) * d[ids]).sum(1)
    lo, hi = np.minimum(s0, s1), np.maximum(s0, s1)
    n = len(seed)
    s_min = np.full(n, np.inf)
    s_max = np.full(n, -np.inf)
    np.minimum.at(s_min, ids, lo)
    np.maximum.at(s_max, ids, hi)
    total = np.bincount(ids, weights=ln, minlength=n)
    return [(m[c], d[c], float(s_min[c]), float(s_max[c]), float(total[c])) for c in range(n)]


def _any_unknown(tri, E, d, t) -> bool:
    """Whether a cell at ``E + t d`` (cell coordinates, ``t`` an array) is unknown or off the raster."""
    H, W = tri.shape
    i = np.floor(E[1] + t * d[1] + 0.5).astype(np.int64)
    j = np.floor(E[0] + t * d[0] + 0.5).astype(np.int64)
    inside = (i >= 0) & (i < H) & (j >= 0) & (j < W)
    return bool((~inside).any() or (tri[i[inside], j[inside]] < 0).any())


def continue_corridor(tri: np.ndarray, frontier_cells: np.ndarray, chains: list, predictable: np.ndarray,
                      config: CorridorConfig, resolution: float):
    """``(rows, cols, states)`` of the continued corridor at a frontier (module docstring), or None.

    ``tri``: the tri-state map (int8); ``frontier_cells``: ``(n, 2)`` row/col; ``chains``: the map's
    :func:`wall_chains`; ``predictable``: bool raster of the unknown cells a hypothesis may fill;
    ``resolution``: m per cell."""
    if config.length_m <= 0 or not chains or len(frontier_cells) == 0:
        return None
    cell = 1.0 / resolution
    near = max(1.0, config.near_m * cell)
    F = np.asarray(frontier_cells, np.float64)[:, ::-1]          # (x, y) = (col, row)
    chains = [c for c in chains if c[4] >= config.min_wall_m * cell]
    if not chains:
        return None
    # every chain end (both ends of each chain): E, the direction d out of it, the chain's extent
    m = np.array([c[0] for c in chains])
    d0 = np.array([c[1] for c in chains])
    s_lo = np.array([c[2] for c in chains])
    s_hi = np.array([c[3] for c in chains])
    E = np.concatenate([m + s_hi[:, None] * d0, m + s_lo[:, None] * d0])
    D = np.concatenate([d0, -d0])
    extent = np.tile(s_hi - s_lo, 2)
    length = np.tile([c[4] for c in chains], 2)
    reach = 2.0 * config.max_width_m * cell
    tree = cKDTree(F)
    # wall ends at the frontier: the candidate jambs across the mouth
    jambs = E[np.isfinite(tree.query(E, distance_upper_bound=near)[0])]
    if not len(jambs):
        return None
    # cheap prefilter: the frontier's box within ``near`` of the box of the wall and its continuation
    a_pt, b_pt = E - (extent[:, None] + near) * D, E + reach * D
    lo, hi = np.minimum(a_pt, b_pt) - near, np.maximum(a_pt, b_pt) + near
    fl, fh = F.min(0), F.max(0)
    cand = np.nonzero((lo <= fh).all(1) & (hi >= fl).all(1))[0]
    best = None
    for k in cand[np.argsort(-length[cand], kind="stable")]:   # longest wall first
        Ek, dk = E[k], D[k]
        nk = np.array([-dk[1], dk[0]])
        along = (F - Ek) @ dk
        across = (F - Ek) @ nk
        # the frontier touches the wall's line, along it or up to ``reach`` beyond its end
        if not ((np.abs(across) <= near) & (along <= reach) & (along >= -extent[k] - near)).any():
            continue
        # the wall runs into unknown space: its line meets an unknown cell within ``reach``
        # beyond its end (doors, recesses and wall pieces too short for a line on the way)
        if not _any_unknown(tri, Ek, dk, np.arange(1.0, reach, 1.0)):
            continue
        side = 1.0 if (across > near).sum() >= (across < -near).sum() else -1.0
        # the opposite jamb: the nearest wall end at the frontier across the mouth
        off = (jambs - Ek) @ nk * side
        ok = (off >= config.min_width_m * cell) & (off <= config.max_width_m * cell)
        if not ok.any():
            continue
        best = (length[k], Ek, dk, side * nk, float(off[ok].min()), float(along.min()), float(along.max()))
        break
    if best is None:
        return None
    _, E, d, n, width, t0, t1 = best
    t_end = max(t1, 0.0) + config.length_m * cell
    # the cells the band covers (sampled at half a cell), classified by their centres' offsets
    t = np.arange(min(t0, 0.0), t_end + 1e-9, 0.5)
    o = np.arange(-0.5, width + 0.5 + 1e-9, 0.5)
    tt, oo = np.meshgrid(t, o, indexing="ij")
    H, W = tri.shape
    rc = np.stack([np.floor(E[1] + tt * d[1] + oo * n[1] + 0.5), np.floor(E[0] + tt * d[0] + oo * n[0] + 0.5)],
                  -1).reshape(-1, 2).astype(np.int64)
    rc = rc[(rc[:, 0] >= 0) & (rc[:, 0] < H) & (rc[:, 1] >= 0) & (rc[:, 1] < W)]
    flat = np.unique(rc[:, 0] * W + rc[:, 1])
    rows, cols = flat // W, flat % W
    rel = np.stack([cols, rows], 1) - E
    ct, co = rel @ d, rel @ n
    wall = (np.abs(co) <= 0.5) | (np.abs(co - width) <= 0.5)
    inner = (co > 0.5) & (co < width - 0.5)
    # an observed wall across the corridor, beyond the mouth, ends it
    across = inner & (ct > 0) & (tri[rows, cols] == 1)
    end = float(ct[across].min()) if across.any() else math.inf
    keep = (inner | (wall & config.walls)) & predictable[rows, cols] & (ct < end) & (ct <= t_end)
    if not keep.any():
        return None
    return rows[keep], cols[keep], wall[keep].astype(np.int8)
