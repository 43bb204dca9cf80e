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

from pslam.core.tristate import FREE, OCCUPIED, check_tristate

_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


def predictable_unknown(tri, min_area: int = 50, open_size: int = 3) -> np.ndarray:
    """Bool mask of the unknown cells a prediction may fill (see module docstring)."""
    tri = check_tristate(tri, "tri")
    unk = (tri < 0).astype(np.uint8)
    if open_size > 1:
        k = np.ones((int(open_size), int(open_size)), np.uint8)
        unk = cv2.morphologyEx(unk, cv2.MORPH_OPEN, k, borderType=cv2.BORDER_CONSTANT, borderValue=1)
    if min_area > 1:
        n, lab, stats, _ = cv2.connectedComponentsWithStats(unk, connectivity=4)
        big = stats[:, cv2.CC_STAT_AREA] >= int(min_area)
        big[0] = False
        return big[lab]
    return unk.astype(bool)


def frontier_mask(tri, predictable=None, include_occupied: bool = False) -> np.ndarray:
    """Bool mask of frontier cells: free (or, optionally, occupied) cells with a 4-neighbour in
    ``predictable`` (default: any unknown cell)."""
    tri = check_tristate(tri, "tri")
    unk = (tri < 0) if predictable is None else np.asarray(predictable, bool)
    near = cv2.dilate(unk.astype(np.uint8), _CROSS, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    known = (tri == FREE) | (include_occupied & (tri == OCCUPIED))
    return near & known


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
    """8-connected clusters of frontier cells with at least ``min_size`` cells, largest first."""
    fm = frontier_mask(tri, predictable, include_occupied).astype(np.uint8)
    n, lab, stats, cent = cv2.connectedComponentsWithStats(fm, connectivity=8)
    if n <= 1:
        return []
    rows, cols = np.nonzero(lab)
    labels = lab[rows, cols]
    order = np.argsort(labels, kind="stable")
    rows, cols, labels = rows[order], cols[order], labels[order]
    starts = np.searchsorted(labels, np.arange(1, n))
    ends = np.searchsorted(labels, np.arange(1, n), side="right")
    out = []
    for k in range(1, n):                      # loop over clusters, not cells
        if stats[k, cv2.CC_STAT_AREA] < min_size:
            continue
        a, b = starts[k - 1], ends[k - 1]
        rc = np.stack([rows[a:b], cols[a:b]], -1)
        c = np.array([cent[k, 1], cent[k, 0]])   # OpenCV centroids are (x, y)
        i = int(np.argmin(((rc - c) ** 2).sum(1)))
        out.append(Frontier(rc, c, (int(rc[i, 0]), int(rc[i, 1]))))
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
