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
not trust these). Measured (``python benchmarks/l_corridor_leg2.py``; ``pslam eval hitrate``) in
docs/learned_predictor.md.

Units: cells throughout; :class:`CorridorConfig` converts from metres with the raster's resolution.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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


def _state(tri, x, y) -> int:
    """Tri-state at cell coordinates ``(x, y)`` (unknown outside the raster)."""
    i, j = int(math.floor(y + 0.5)), int(math.floor(x + 0.5))
    H, W = tri.shape
    return int(tri[i, j]) if 0 <= i < H and 0 <= j < W else -1


def wall_chains(lines: Lines, angle_tol: float = math.radians(3.0), offset_tol: float = 1.5):
    """Collinear wall segments joined into chains (a wall broken by doors or recesses):
    ``[(point, direction, s_min, s_max, length)]``, ``point + s·direction`` spanning the chain
    (cell coordinates), ``length`` the summed segment lengths. Greedy, longest segment first."""
    order = np.argsort(-lines.length, kind="stable")
    used = np.zeros(len(lines), bool)
    out = []
    for k in order:                               # loop over segments (tens), not cells
        if used[k]:
            continue
        d = np.array([math.cos(lines.angle[k]), math.sin(lines.angle[k])])
        n = np.array([-d[1], d[0]])
        m = 0.5 * (lines.p0[k] + lines.p1[k])
        dang = np.abs((lines.angle - lines.angle[k] + np.pi / 2) % np.pi - np.pi / 2)
        off0 = np.abs((lines.p0 - m) @ n)
        off1 = np.abs((lines.p1 - m) @ n)
        grp = ~used & (dang <= angle_tol) & (off0 <= offset_tol) & (off1 <= offset_tol)
        used |= grp
        s = np.concatenate([(lines.p0[grp] - m) @ d, (lines.p1[grp] - m) @ d])
        out.append((m, d, float(s.min()), float(s.max()), float(lines.length[grp].sum())))
    return out


def continue_corridor(tri: np.ndarray, frontier_cells: np.ndarray, lines: Lines, predictable: np.ndarray,
                      config: CorridorConfig, resolution: float):
    """``(rows, cols, states)`` of the continued corridor at a frontier (module docstring), or None.

    ``tri``: the tri-state map (int8); ``frontier_cells``: ``(n, 2)`` row/col; ``predictable``:
    bool raster of the unknown cells a hypothesis may fill; ``resolution``: m per cell."""
    if config.length_m <= 0 or len(lines) == 0 or len(frontier_cells) == 0:
        return None
    cell = 1.0 / resolution
    near = max(1.0, config.near_m * cell)
    F = np.asarray(frontier_cells, np.float64)[:, ::-1]          # (x, y) = (col, row)
    chains = [c for c in wall_chains(lines) if c[4] >= config.min_wall_m * cell]
    ends = np.array([c[0] + s * c[1] for c in chains for s in (c[2], c[3])]).reshape(-1, 2)
    # wall ends at the frontier: the candidate jambs across the mouth
    jambs = ends[[np.min(np.hypot(*(F - e).T)) <= near for e in ends]] if len(ends) else ends
    reach = 2.0 * config.max_width_m * cell
    best = None
    for m, d0, s_min, s_max, length in chains:                  # loop over walls
        for sign, s_end in ((1.0, s_max), (-1.0, s_min)):
            d = sign * d0
            n = np.array([-d[1], d[0]])
            E = m + s_end * d0
            along = (F - E) @ d
            across = (F - E) @ n
            # the frontier touches the wall's line, along it or up to ``reach`` beyond its end
            on_wall = (np.abs(across) <= near) & (along <= reach) & (along >= (s_min - s_end) * sign - near)
            if not on_wall.any():
                continue
            # the wall runs into unknown space: its line meets an unknown cell within ``reach``
            # beyond its end (doors, recesses and wall pieces too short for a line on the way)
            if all(_state(tri, *(E + t * d)) >= 0 for t in np.arange(1.0, reach, 1.0)):
                continue
            side = 1.0 if (across > near).sum() >= (across < -near).sum() else -1.0
            # the opposite jamb: the nearest wall end at the frontier across the mouth
            if not len(jambs):
                continue
            off = (jambs - E) @ n * side
            ok = (off >= config.min_width_m * cell) & (off <= config.max_width_m * cell)
            if not ok.any():
                continue
            width = float(off[ok].min())
            if best is None or length > best[0]:
                best = (length, E, d, side * n, width, float(along.min()), float(along.max()))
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
    rc = np.unique(rc, axis=0)
    rows, cols = rc[:, 0], rc[:, 1]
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
