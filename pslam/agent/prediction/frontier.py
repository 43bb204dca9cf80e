"""Frontiers of a tri-state occupancy raster and the choice of prediction targets (step 1).

Tri-state rasters: int8 ``[row, col]`` (row 0 = lowest y), ``1`` occupied, ``0`` free, ``-1``
unknown. A **frontier cell** is a known-free cell with an unknown 4-neighbour (Yamauchi 1997).
Only unknown space that can hold structure counts: the *predictable* unknown cells are the unknown
mask after a morphological opening with a ``open_size`` square (which removes the one-cell
speckle left between diverging lidar beams) restricted to connected unknown regions of at least
``min_area`` cells. Frontier cells are grouped into 8-connected clusters; each cluster's **target**
is its cell nearest to the cluster's centroid.

With ``include_occupied=True`` occupied cells next to predictable unknown space (the far side of a
wall) are frontier cells too, which lets a predictor extrapolate beyond walls (e.g. into a wing that
cannot be entered); it is off by default.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from pslam.core.tristate import FREE, OCCUPIED, check_tristate


@njit(cache=True)
def _large_components(lab, n, min_area, large=0, extra=0):
    """Bool mask of the cells of ``lab`` (labels ``0 .. n-1``, 0 = background) whose component
    has at least ``min_area`` cells, counting ``extra`` more cells for label ``large`` (> 0)."""
    area = np.zeros(n, np.int64)
    H, W = lab.shape
    for i in range(H):
        for j in range(W):
            area[lab[i, j]] += 1
    if large > 0:
        area[large] += extra
    out = np.zeros((H, W), np.bool_)
    for i in range(H):
        for j in range(W):
            k = lab[i, j]
            out[i, j] = k > 0 and area[k] >= min_area
    return out


@njit(cache=True)
def _frontier_kernel(tri, near, include_occupied):
    """uint8 mask: free (or, with ``include_occupied``, occupied) cells with a 4-neighbour in ``near``."""
    H, W = tri.shape
    out = np.zeros((H, W), np.uint8)
    for i in range(H):
        for j in range(W):
            t = tri[i, j]
            if not (t == FREE or (include_occupied and t == OCCUPIED)):
                continue
            if ((i > 0 and near[i - 1, j]) or (i + 1 < H and near[i + 1, j])
                    or (j > 0 and near[i, j - 1]) or (j + 1 < W and near[i, j + 1])):
                out[i, j] = 1
    return out


@njit(cache=True)
def _group_cells(lab, n):
    """Cells of each label of ``lab`` (labels ``1 .. n-1``): ``(rows, cols, starts)`` with label
    ``k``'s cells, in raster order, at ``starts[k]:starts[k+1]``, and the per-label sums of rows
    and cols (int64, for the centroids)."""
    H, W = lab.shape
    cnt = np.zeros(n + 1, np.int64)
    sr = np.zeros(n, np.int64)
    sc = np.zeros(n, np.int64)
    for i in range(H):
        for j in range(W):
            k = lab[i, j]
            if k > 0:
                cnt[k + 1] += 1
                sr[k] += i
                sc[k] += j
    for k in range(1, n + 1):
        cnt[k] += cnt[k - 1]
    m = cnt[n]
    rows = np.empty(m, np.int64)
    cols = np.empty(m, np.int64)
    pos = cnt[:n].copy()
    for i in range(H):
        for j in range(W):
            k = lab[i, j]
            if k > 0:
                rows[pos[k]] = i
                cols[pos[k]] = j
                pos[k] += 1
    return rows, cols, cnt, sr, sc


@njit(cache=True)
def _cluster_targets(rows, cols, starts, sr, sc):
    """Per label ``k`` (of :func:`_group_cells`): its centroid ``(row, col)`` = sums / area, and the
    index (into ``rows``) of its first cell nearest the centroid by ``(r − c_r)² + (c − c_c)²``
    (float64, in this order: the same values and tie-break as ``argmin(((rc − c) ** 2).sum(1))``)."""
    n = sr.shape[0]
    cent = np.zeros((n, 2))
    near = np.zeros(n, np.int64)
    for k in range(1, n):
        a, b = starts[k], starts[k + 1]
        if b == a:
            continue
        cr = sr[k] / (b - a)
        cc = sc[k] / (b - a)
        cent[k, 0], cent[k, 1] = cr, cc
        best = np.inf
        for m in range(a, b):
            dr = rows[m] - cr
            dc = cols[m] - cc
            d = dr * dr + dc * dc
            if d < best:
                best, near[k] = d, m
    return cent, near


def known_box(tri, margin: int):
    """``(r0, r1, c0, c1)``: the bounding box of the known cells of ``tri`` grown by ``margin``
    cells and clipped to the raster (None when no cell is known)."""
    known = tri >= 0
    rows = np.flatnonzero(known.any(axis=1))
    if not len(rows):
        return None
    cols = np.flatnonzero(known.any(axis=0))
    H, W = tri.shape
    return (max(0, int(rows[0]) - margin), min(H, int(rows[-1]) + 1 + margin),
            max(0, int(cols[0]) - margin), min(W, int(cols[-1]) + 1 + margin))


def predictable_unknown(tri, min_area: int = 50, open_size: int = 3) -> np.ndarray:
    """Bool mask of the unknown cells a prediction may fill (see module docstring).

    Computed on the known cells' bounding box grown by ``open_size`` cells when unknown cells
    surround that box on every side (the same mask): outside it every cell is unknown, so the
    opening keeps them all and they are one component, the ring around the box; the component
    of the box's corner cell (in the grown margin, unknown) is that ring, its area in the box plus
    the cells outside."""
    tri = check_tristate(tri, "tri")
    o = max(int(open_size), 1)
    box = known_box(tri, o)
    H, W = tri.shape
    if box is None or box[0] == 0 or box[2] == 0 or box[1] == H or box[3] == W or min_area <= 1:
        return _predictable_in(tri, min_area, open_size)
    r0, r1, c0, c1 = box
    inside = _predictable_in(tri[r0:r1, c0:c1], min_area, open_size, H * W - (r1 - r0) * (c1 - c0))
    out = np.full(tri.shape, inside[0, 0])          # outside the box: the ring, as its corner cell
    out[r0:r1, c0:c1] = inside
    return out


def _predictable_in(tri, min_area, open_size, ring_extra: int = 0) -> np.ndarray:
    """:func:`predictable_unknown` on the raster ``tri`` as it is; ``ring_extra`` > 0: the component
    of its corner cell has that many cells more (the ring around a box, see :func:`predictable_unknown`)."""
    unk = (tri < 0).astype(np.uint8)
    if open_size > 1:
        k = np.ones((int(open_size), int(open_size)), np.uint8)
        unk = cv2.morphologyEx(unk, cv2.MORPH_OPEN, k, borderType=cv2.BORDER_CONSTANT, borderValue=1)
    if min_area > 1:   # labels + a numba area count: 3-5x faster than connectedComponentsWithStats
        n, lab = cv2.connectedComponents(unk, connectivity=4)
        return _large_components(lab, n, int(min_area), int(lab[0, 0]) if ring_extra else 0, int(ring_extra))
    return unk.astype(bool)


def frontier_mask(tri, predictable=None, include_occupied: bool = False) -> np.ndarray:
    """Bool mask of frontier cells: free (or, optionally, occupied) cells with a 4-neighbour in
    ``predictable`` (default: any unknown cell)."""
    tri = check_tristate(tri, "tri")
    unk = (tri < 0) if predictable is None else np.asarray(predictable, bool)
    if unk.shape != tri.shape:
        raise ValueError(f"predictable must have the map's shape {tri.shape}, got {unk.shape}")
    out = _frontier_kernel(np.ascontiguousarray(tri, np.int8), np.ascontiguousarray(unk), bool(include_occupied))
    return out.view(bool)


@dataclass
class Frontier:
    """One cluster of frontier cells. ``cells``: ``(n, 2)`` (row, col); ``centroid``: (row, col)
    float; ``target``: the cluster cell nearest the centroid (row, col)."""

    cells: np.ndarray
    centroid: np.ndarray
    target: tuple[int, int]

    @property
    def size(self) -> int:
        return len(self.cells)


def find_frontiers(tri, min_size: int = 5, predictable=None, include_occupied: bool = False) -> list[Frontier]:
    """8-connected clusters of frontier cells with at least ``min_size`` cells, largest first.

    Frontier cells are known, so the work is done on the known cells' bounding box (grown by one
    cell for their neighbours); labels there come in the whole raster's order."""
    tri = check_tristate(tri, "tri")
    box = known_box(tri, 1)
    if box is None:
        return []
    r0, r1, c0, c1 = box
    unk = (tri < 0) if predictable is None else np.asarray(predictable, bool)
    if unk.shape != tri.shape:
        raise ValueError(f"predictable must have the map's shape {tri.shape}, got {unk.shape}")
    fm = frontier_mask(tri[r0:r1, c0:c1], unk[r0:r1, c0:c1], include_occupied).view(np.uint8)
    n, lab = cv2.connectedComponents(fm, connectivity=8)
    if n <= 1:
        return []
    # the cells of each label in raster order, and the centroids sum/area as OpenCV's stats give them
    rows, cols, starts, sr, sc = _group_cells(lab, n)
    area = np.diff(starts)[:n]
    rows += r0
    cols += c0
    sr += r0 * area
    sc += c0 * area
    cent, near = _cluster_targets(rows, cols, starts, sr, sc)
    allrc = np.stack([rows, cols], -1)
    out = []
    for k in range(1, n):                      # loop over clusters, not cells
        a, b = starts[k], starts[k + 1]
        if b - a < min_size:
            continue
        out.append(Frontier(allrc[a:b].copy(), cent[k], (int(rows[near[k]]), int(cols[near[k]]))))
    out.sort(key=lambda f: -f.size)
    return out


TARGET_STRATEGIES = ("size", "nearest", "size_over_distance")


def select_targets(frontiers: list[Frontier], max_targets: int = 4, strategy: str = "size",
                   robot_rc=None) -> list[Frontier]:
    """Choose up to ``max_targets`` frontiers.

    ``size``: largest clusters first. ``nearest``: nearest target to ``robot_rc`` (row, col)
    first. ``size_over_distance``: highest ``size / (1 + distance in cells)`` first.
    """
    if strategy not in TARGET_STRATEGIES:
        raise ValueError(f"target strategy must be one of {TARGET_STRATEGIES}, got {strategy!r}")
    if not frontiers:
        return []
    if strategy != "size" and robot_rc is None:
        raise ValueError(f"target strategy {strategy!r} needs the robot's cell")
    size = np.array([f.size for f in frontiers], float)
    if strategy == "size":
        key = -size
    else:
        t = np.array([f.target for f in frontiers], float)
        dist = np.hypot(*(t - np.asarray(robot_rc, float)).T)
        key = dist if strategy == "nearest" else -size / (1.0 + dist)
    order = np.argsort(key, kind="stable")[:max(int(max_targets), 0)]
    return [frontiers[i] for i in order]
