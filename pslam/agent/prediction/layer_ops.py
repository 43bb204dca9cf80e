"""Numba kernels of the hypotheses layer: per-cell verification and pruning (no whole-raster masks).

The rules are those of :mod:`pslam.agent.prediction.hypothesis` (its module docstring and
:meth:`~pslam.agent.prediction.hypothesis.HypothesisLayer.agreement_masks` /
:meth:`~pslam.agent.prediction.hypothesis.HypothesisLayer.prune_disconnected`); these kernels give
the same booleans, evaluated only where they are needed: at the cells of the live hypotheses
(verification), or by flood fills over the layer's unknown cells (pruning), instead of dilations
and connected components of the whole raster. Rasters are ``[row, col]`` of the prediction raster:
``tri`` the tri-state map (int8: 1 occupied, 0 free, -1 unknown), ``state`` the layer's predicted
states (int8: 1 occupied, 0 free, -1 none). Neighbourhoods are clipped at the raster's edge (cells
outside count as absent), as OpenCV's dilation with its default border does.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _any_within(a, value, i, j, tol):
    """True if ``a`` equals ``value`` at some cell within Chebyshev distance ``tol`` of ``(i, j)``."""
    H, W = a.shape
    for y in range(max(i - tol, 0), min(i + tol + 1, H)):
        for x in range(max(j - tol, 0), min(j + tol + 1, W)):
            if a[y, x] == value:
                return True
    return False


@njit(cache=True)
def agreement_at(tri, state, rows, cols, tol, grazing_guard):
    """``(observed, agrees)`` bool arrays at cells ``(rows, cols)``: the values of
    :meth:`~pslam.agent.prediction.hypothesis.HypothesisLayer.agreement_masks` there (``tol``: the
    verification tolerance in cells, Chebyshev)."""
    n = rows.shape[0]
    observed = np.zeros(n, np.bool_)
    agrees = np.zeros(n, np.bool_)
    for m in range(n):
        i, j = rows[m], cols[m]
        t = tri[i, j]
        p = state[i, j]
        obs = t >= 0
        if obs and grazing_guard and p == 1 and t == 0 and _any_within(tri, -1, i, j, tol):
            obs = False
        observed[m] = obs
        if p == 1:
            agrees[m] = _any_within(tri, 1, i, j, tol)
        else:
            agrees[m] = t == 0 or (t == 1 and _any_within(state, 1, i, j, tol))
    return observed, agrees


@njit(cache=True)
def prune_cells(tri, state, wall_cells):
    """Flat indices (raster order) of the layer cells
    :meth:`~pslam.agent.prediction.hypothesis.HypothesisLayer.prune_disconnected` drops.

    A 4-connected component of predicted-free unknown cells lies in a passable component (observed
    free ∪ predicted free) with an observed-free cell iff one of its cells has an observed-free
    4-neighbour (the first cell off the component on a path to that free cell is free); those
    components are kept (flood fill from such cells). Predicted-occupied unknown cells are kept
    within ``wall_cells`` 8-neighbour steps through predicted-occupied cells of the kept space
    (observed free ∪ kept predicted free): a breadth-first search by levels, the same sets as the
    repeated dilation ``near |= dilate(near) & pocc``. One pass over the raster, then work on the
    layer's cells only.
    """
    H, W = tri.shape
    # 0 none, 1 predicted free, 2 predicted free kept, 3 predicted occupied, 4 predicted occupied kept
    lab = np.zeros((H, W), np.uint8)
    cells = np.empty(H * W, np.int64)   # layer cells in raster order
    nc = 0
    n_free = 0
    for i in range(H):
        for j in range(W):
            if tri[i, j] < 0 and state[i, j] >= 0:
                if state[i, j] == 0:
                    lab[i, j] = 1
                    n_free += 1
                else:
                    lab[i, j] = 3
                cells[nc] = i * W + j
                nc += 1
    di4 = (-1, 1, 0, 0)
    dj4 = (0, 0, -1, 1)
    stack = np.empty(n_free + 1, np.int64)
    top = 0
    for a in range(nc):                # seeds: predicted-free cells with an observed-free 4-neighbour
        i, j = cells[a] // W, cells[a] % W
        if lab[i, j] != 1:
            continue
        for d in range(4):
            y, x = i + di4[d], j + dj4[d]
            if 0 <= y < H and 0 <= x < W and tri[y, x] == 0:
                lab[i, j] = 2
                stack[top] = cells[a]
                top += 1
                break
    while top > 0:                      # flood fill over predicted-free cells, 4-connected
        top -= 1
        i, j = stack[top] // W, stack[top] % W
        for d in range(4):
            y, x = i + di4[d], j + dj4[d]
            if 0 <= y < H and 0 <= x < W and lab[y, x] == 1:
                lab[y, x] = 2
                stack[top] = y * W + x
                top += 1
    if wall_cells > 0:
        level = np.empty(nc - n_free + 1, np.int64)
        nl = 0
        for a in range(nc):            # level 1: predicted-occupied cells 8-adjacent to the kept space
            i, j = cells[a] // W, cells[a] % W
            if lab[i, j] != 3:
                continue
            hit = False
            for y in range(max(i - 1, 0), min(i + 2, H)):
                for x in range(max(j - 1, 0), min(j + 2, W)):
                    if tri[y, x] == 0 or lab[y, x] == 2:
                        hit = True
            if hit:
                level[nl] = cells[a]
                nl += 1
        for m in range(nl):
            lab[level[m] // W, level[m] % W] = 4
        nxt = np.empty(nc - n_free + 1, np.int64)
        for _ in range(wall_cells - 1):  # levels 2 .. wall_cells
            nn = 0
            for m in range(nl):
                i, j = level[m] // W, level[m] % W
                for y in range(max(i - 1, 0), min(i + 2, H)):
                    for x in range(max(j - 1, 0), min(j + 2, W)):
                        if lab[y, x] == 3:
                            lab[y, x] = 4
                            nxt[nn] = y * W + x
                            nn += 1
            if nn == 0:
                break
            level, nxt = nxt, level
            nl = nn
    nd = 0
    for a in range(nc):                # dropped: predicted free not kept, predicted occupied not kept
        v = lab[cells[a] // W, cells[a] % W]
        if v == 1 or v == 3:
            cells[nd] = cells[a]
            nd += 1
    return cells[:nd].copy()


def prune_mask(tri, state, wall_cells) -> np.ndarray:
    """:func:`prune_cells` as a bool raster."""
    drop = np.zeros(tri.shape, np.bool_)
    drop.ravel()[prune_cells(tri, state, wall_cells)] = True
    return drop
