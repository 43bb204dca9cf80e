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
  the hidden side of an observed wall, and stays — or, given the fine map the raster was made from
  (:class:`FineMap`), stays only where that wall's far face reaches it: :func:`hidden_side_reached`);
* drops a predicted wall cell farther than ``snap`` from every line and at least ``drop_beyond``
  cells from every observed wall: nothing observed says where that wall is (the floor it bounds is
  still predicted);
* keeps the rest where it is.

Cells are ``(row, col)`` of the prediction raster; lines in cell coordinates ``x = col``,
``y = row`` (:class:`~pslam.agent.prediction.features.Lines`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pslam.agent.prediction.features import Lines


@dataclass(frozen=True)
class FineMap:
    """The fine tri-state raster (int8, ``-1`` unknown) a prediction raster was coarsened from by
    :func:`~pslam.core.tristate.downsample_tristate` with ``factor`` and ``offset`` (fine
    ``(row, col)`` cells dropped at the low edge): coarse cell ``(R, C)`` holds fine rows
    ``offset[0] + R·factor …`` and columns ``offset[1] + C·factor …``."""

    tri: np.ndarray
    factor: int
    offset: tuple[int, int] = (0, 0)


def align_walls(rows, cols, values, lines: Lines, min_wall: float, observed, allowed, snap: float = 1.5,
                on_line: float = 0.75, drop_beyond: float = 0.0,
                fine: FineMap | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rows, cols, values)`` of a prediction (``values``: 1 occupied, 0 free) with its occupied
    cells aligned to the segments of ``lines`` at least ``min_wall`` cells long (module docstring;
    offsets are perpendicular distances in cells to the segments' infinite lines).
    ``observed``: the tri-state map (int8, ``-1`` unknown); ``allowed``: bool raster of the cells
    the prediction may take — a wall cell to be moved whose cell on the line is neither observed
    nor allowed is dropped. ``drop_beyond`` (cells; 0 = off): the distance from observed walls
    beyond which a wall off every line is dropped. ``fine``: the fine map ``observed`` was made
    from, to keep a hidden-side wall cell only where the observed wall reaches it (None: always).
    A free cell of the prediction that a moved wall lands on becomes occupied; the cell a wall left
    is no longer predicted."""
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
    hidden = np.nonzero(move)[0][seen]
    stays[hidden] = True                              # the hidden side of an observed wall
    if fine is not None and len(hidden):
        stays[hidden] = hidden_side_reached(fine, tr[seen], tc[seen], ro[hidden], co[hidden])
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


def wall_thickness(fine_tri, max_cells: int = 12, min_runs: int = 10) -> int | None:
    """Fine cells from one face of a wall to its other in the fine tri-state raster ``fine_tri``:
    the most common length, less one, of its runs of 2 to ``max_cells`` occupied cells with a free
    cell at both ends, along rows and columns (walls seen from both sides), or None with fewer than
    ``min_runs`` such runs. Runs of one cell are left out: a face whose neighbour grazing beams
    carved free, a post or a door jamb as often as a wall (with them, ad hoc, the simulator's thin
    walls read 0 instead of 1 in 8 of the 31 crops measured on generated offices 100, 101, 105 and
    127)."""
    a = np.asarray(fine_tri, np.int8)
    counts = np.zeros(max_cells + 1, np.int64)
    for m in (a, a.T):
        if m.shape[1] < 4:
            continue
        occ = m == 1
        pad = np.zeros((m.shape[0], 1), bool)
        r0, c0 = np.nonzero(occ & ~np.hstack([pad, occ[:, :-1]]))   # run starts and ends, row-major:
        r1, c1 = np.nonzero(occ & ~np.hstack([occ[:, 1:], pad]))    # paired in order
        ok = (c0 > 0) & (c1 < m.shape[1] - 1) & (c1 > c0) & (c1 - c0 < max_cells)
        r0, c0, c1 = r0[ok], c0[ok], c1[ok]
        ok = (m[r0, c0 - 1] == 0) & (m[r0, c1 + 1] == 0)
        counts += np.bincount(c1[ok] - c0[ok] + 1, minlength=max_cells + 1)
    if counts.sum() < min_runs:
        return None
    return int(np.argmax(counts)) - 1


def hidden_side_reached(fine: FineMap, line_rows, line_cols, rows, cols, margin: int = 60) -> np.ndarray:
    """For each predicted wall cell ``(rows, cols)`` across from an observed wall cell ``(line_rows,
    line_cols)`` of the prediction raster, seen from the other side: does that wall reach it? Its
    observed face is the nearest occupied fine cell of the line cell along the way to the
    predicted cell, ``j`` fine cells into it; its far face lies :func:`wall_thickness` fine cells
    further (measured on the fine map within ``margin`` coarse cells of the cells asked about), so
    it reaches the predicted cell when ``j + thickness ≥ factor``. True (keep) where the thickness
    is not measured or the line cell holds no occupied fine cell."""
    line_rows, line_cols, rows, cols = (np.asarray(v, np.int64) for v in (line_rows, line_cols, rows, cols))
    keep = np.ones(len(rows), bool)
    f, (fr0, fc0) = int(fine.factor), fine.offset
    if not len(rows) or f < 2:
        return keep
    H, W = fine.tri.shape
    R0 = max(int(min(line_rows.min(), rows.min())) - margin, 0) * f + fr0
    C0 = max(int(min(line_cols.min(), cols.min())) - margin, 0) * f + fc0
    R1 = min((int(max(line_rows.max(), rows.max())) + margin + 1) * f + fr0, H)
    C1 = min((int(max(line_cols.max(), cols.max())) + margin + 1) * f + fc0, W)
    t = wall_thickness(fine.tri[R0:R1, C0:C1])
    if t is None:
        return keep
    dr, dc = rows - line_rows, cols - line_cols
    across_cols = np.abs(dc) >= np.abs(dr)            # the step from the line cell is along a row
    ar = np.arange(f)
    fr = (line_rows * f + fr0)[:, None, None] + ar[None, :, None]
    fc = (line_cols * f + fc0)[:, None, None] + ar[None, None, :]
    inside = (fr[:, -1, 0] < H) & (fc[:, 0, -1] < W)
    block = fine.tri[np.minimum(fr, H - 1), np.minimum(fc, W - 1)] == 1          # (n, f, f)
    prof = np.where(across_cols[:, None], block.any(1), block.any(2))            # along the step
    back = np.where(across_cols, dc, dr) < 0
    prof[back] = prof[back, ::-1]
    j = np.argmax(prof, 1)                            # the face: the nearest occupied fine cell
    has = inside & prof.any(1)
    keep[has] = j[has] + t >= f
    return keep
