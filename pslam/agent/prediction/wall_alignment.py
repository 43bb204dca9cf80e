"""Predicted walls aligned to the building's observed wall lines.

A registration copies a reference room onto the target (Chang et al., IEEE T-RO 2007, step 4).
Where the two rooms differ in size by a few centimetres, or the raster cuts them at another phase,
the copied walls land one cell beside the line of the target's own walls. On generated offices
100-119 (registration, known poses; ad hoc count at each hypothesis, scored like ``occ prec``) the
predicted walls within 0.75 cell of the infinite line of an observed wall segment were 94.7-98.1 %
right, those 0.75-1.5 cells off one 30.7-69.9 %, those farther from every line 63.8 % (52.0 %
where also 1.2 m or more from every observed wall). The walls of one building line up (a room's back
wall continues its neighbour's, a corridor's wall runs on past its doors: the alignment prior of
floor-plan reconstruction, cf. the Manhattan-world assumption of Coughlan & Yuille, ICCV 1999,
without its fixed directions). So :func:`align_walls`

* moves a predicted wall cell between ``on_line`` and ``snap`` cells off its nearest such line onto
  the line, unless the cell across from it on the line is already observed (then the prediction is
  the hidden side of an observed wall, and stays);
* drops a predicted wall cell farther than ``snap`` from every line and at least ``drop_beyond``
  cells from every observed wall: nothing observed says where that wall is (the floor it bounds is
  still predicted);
* keeps the rest where it is.

Cells are ``(row, col)`` of the prediction raster; lines in cell coordinates ``x = col``,
``y = row`` (:class:`~pslam.agent.prediction.features.Lines`).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from pslam.agent.prediction.features import Lines


def align_walls(rows, cols, values, lines: Lines, min_wall: float, observed, allowed, snap: float = 1.5,
                on_line: float = 0.75, drop_beyond: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rows, cols, values)`` of a prediction (``values``: 1 occupied, 0 free) with its occupied
    cells aligned to the segments of ``lines`` at least ``min_wall`` cells long (module docstring;
    offsets are perpendicular distances in cells to the segments' infinite lines).
    ``observed``: the tri-state map (int8, ``-1`` unknown); ``allowed``: bool raster of the cells
    the prediction may take — a wall cell to be moved whose cell on the line is neither observed
    nor allowed is dropped. ``drop_beyond`` (cells; 0 = off): the distance from observed walls
    beyond which a wall off every line is dropped. A free cell of the prediction that a moved wall
    lands on becomes occupied; the cell a wall left is no longer predicted."""
    rows, cols, values = (np.asarray(a) for a in (rows, cols, values))
    occ = values == 1
    keep = lines.length >= min_wall
    if not occ.any() or not keep.any():
        return rows, cols, values
    d = lines.direction[keep]
    normal = np.stack([-d[:, 1], d[:, 0]], -1)
    ro, co = rows[occ], cols[occ]
    pts = np.stack([co, ro], -1).astype(float)
    off = ((pts[:, None, :] - lines.p0[keep][None]) * normal[None]).sum(-1)     # (walls, lines)
    near = np.argmin(np.abs(off), 1)
    o = off[np.arange(len(ro)), near]
    move = (np.abs(o) >= on_line) & (np.abs(o) < snap)
    on = pts[move] - o[move, None] * normal[near[move]]
    tr, tc = np.round(on[:, 1]).astype(int), np.round(on[:, 0]).astype(int)
    H, W = observed.shape
    inside = (tr >= 0) & (tr < H) & (tc >= 0) & (tc < W)
    seen = np.zeros(len(tr), bool)
    seen[inside] = observed[tr[inside], tc[inside]] >= 0
    takes = inside & ~seen
    takes[takes] = allowed[tr[takes], tc[takes]]
    stays = ~move
    stays[np.nonzero(move)[0][seen]] = True          # the hidden side of an observed wall
    far = np.abs(o) >= snap
    if drop_beyond > 0 and far.any():
        stays[far] &= _wall_distance(observed, ro[far], co[far], drop_beyond) < drop_beyond
    walls = np.unique(np.concatenate([ro[stays] * W + co[stays], tr[takes] * W + tc[takes]]))
    fr, fc = rows[~occ], cols[~occ]
    free = ~np.isin(fr * W + fc, walls)
    out_r = np.concatenate([fr[free], walls // W])
    out_c = np.concatenate([fc[free], walls % W])
    out_v = np.concatenate([np.zeros(int(free.sum()), values.dtype), np.ones(len(walls), values.dtype)])
    return out_r, out_c, out_v


def _wall_distance(observed, rows, cols, reach: float) -> np.ndarray:
    """Distance (cells) from each cell ``(rows, cols)`` to the nearest observed occupied cell, exact
    below ``reach`` (computed on the cells' bounding box grown by ``reach``, so the cost follows
    the prediction, not the map)."""
    m = int(math.ceil(reach)) + 1
    H, W = observed.shape
    r0, c0 = max(int(rows.min()) - m, 0), max(int(cols.min()) - m, 0)
    r1, c1 = min(int(rows.max()) + m + 1, H), min(int(cols.max()) + m + 1, W)
    crop = np.asarray(observed[r0:r1, c0:c1]) != 1
    dist = cv2.distanceTransform(crop.astype(np.uint8), cv2.DIST_L2, 3)
    return dist[rows - r0, cols - c0]
