"""Incremental coarse views of an occupancy grid: the pieces both agents use to keep their
prediction-raster maps up to date in a window instead of rebuilding them every step.

A scan changes only the fine cells inside the bounding box of the sensor and the beams' endpoints
(:func:`scan_box`); two grids on one :class:`~pslam.agent.slam.occupancy_grid.MapStore` differ only
in the tiles their tables do not share (:func:`tile_diff_box`: a tile index held by both grids
cannot have been written in place, copy-on-write copies it first). :func:`coarse_window_kernel`
rebuilds a window of the coarse observed map (the fine tri-state coarsened as
:func:`~pslam.core.tristate.downsample_tristate`) and of the predicted states of its
unknown cells straight from the tiles, so the arrays equal the full recomputation's. Boxes are
``(rows, cols)`` slices of the coarse raster, or fine ``(r0, r1, c0, c1)`` half-open bounds.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from pslam.core.geometry import GridSpec

#: Cells of margin around a scan's bounding box (the numba ray kernel and numpy may round an
#: endpoint's coordinate differently by an ulp; the box only needs to be a superset).
BOX_MARGIN = 2


def scan_box(pose, ranges: np.ndarray, cos_a: np.ndarray, sin_a: np.ndarray, spec, grid_config,
             max_range: float) -> tuple[int, int, int, int]:
    """Fine cells ``(r0, r1, c0, c1)`` (half-open, unclipped) a scan integrated at ``pose`` (world
    frame) can have changed; ``cos_a`` / ``sin_a``: of the beam angles (sensor frame)."""
    gc = grid_config
    reach = np.where((ranges >= max_range) | (ranges > gc.usable_range), min(gc.usable_range, max_range), ranges)
    reach = np.where(ranges >= gc.min_range, reach, 0.0)      # skipped beams (and NaN)
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    ca = c * cos_a - s * sin_a           # cos(th + angle), sin(th + angle)
    sa = s * cos_a + c * sin_a
    inv = 1.0 / spec.resolution
    fx = (x - spec.origin_x) * inv
    fy = (y - spec.origin_y) * inv
    ex = fx + reach * ca * inv
    ey = fy + reach * sa * inv
    c0 = math.floor(min(fx, float(ex.min()))) - BOX_MARGIN
    c1 = math.floor(max(fx, float(ex.max()))) + BOX_MARGIN + 1
    r0 = math.floor(min(fy, float(ey.min()))) - BOX_MARGIN
    r1 = math.floor(max(fy, float(ey.max()))) + BOX_MARGIN + 1
    return r0, r1, c0, c1


def tile_diff_box(table_a: np.ndarray, table_b: np.ndarray, tile_size: int):
    """Fine cells ``(r0, r1, c0, c1)`` holding every tile where two tile tables differ (None if none).
    O(tiles), 1/``tile_size²`` of the cells; for a change of best particle only."""
    d = table_a != table_b
    rows = np.flatnonzero(d.any(axis=1))
    if not len(rows):
        return None
    cols = np.flatnonzero(d.any(axis=0))
    T = int(tile_size)
    return int(rows[0]) * T, (int(rows[-1]) + 1) * T, int(cols[0]) * T, (int(cols[-1]) + 1) * T


def fine_union(a, b):
    """Bounding box of two fine ``(r0, r1, c0, c1)`` boxes (either may be None)."""
    if a is None:
        return b
    if b is None:
        return a
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


def coarse_slices(box, factor: int, shape) -> tuple[slice, slice]:
    """The coarse ``(rows, cols)`` slices (clipped to ``shape``) covering a fine box."""
    r0, r1, c0, c1 = box
    f = int(factor)
    H, W = shape
    r0, c0 = min(H, max(0, r0 // f)), min(W, max(0, c0 // f))
    r1, c1 = max(r0, min(H, -(-r1 // f))), max(c0, min(W, -(-c1 // f)))
    return slice(r0, r1), slice(c0, c1)


@njit(cache=True, inline="always")
def _block_state(table, pool_lo, shift, mask, f, lut, R, C):
    """The coarse cell ``(R, C)``: the max of the fine tri-states ``lut[log-odds + 128]`` over its
    ``f × f`` block, straight from the tiles (a missing tile is never observed)."""
    v = -1
    for i in range(f):
        rr = R * f + i
        trow = table[rr >> shift]
        pr = rr & mask
        for j in range(f):
            cc = C * f + j
            t = trow[cc >> shift]
            u = lut[128] if t < 0 else lut[np.int32(pool_lo[t, pr, cc & mask]) + 128]
            if u > v:
                v = u
    return v


@njit(cache=True)
def coarse_window_kernel(table, pool_lo, shift, f, lut, r0, r1, c0, c1, observed, state, predicted, use_state):
    """Coarse cells ``[r0:r1, c0:c1]`` of the observed map straight from the grid's tiles — the
    fine tri-state of :meth:`OccupancyGrid.tri_state` (``lut[log-odds + 128]``) coarsened by ``f``
    as :func:`downsample_tristate` (max over the block) — and, with ``use_state``, the predicted
    states (``state`` where the coarse cell is unknown, else -1). Returns how many predicted cells
    changed."""
    mask = (1 << shift) - 1
    for R in range(r0, r1):
        for C in range(c0, c1):
            observed[R, C] = _block_state(table, pool_lo, shift, mask, f, lut, R, C)
    changed = 0
    if use_state:
        for R in range(r0, r1):
            for C in range(c0, c1):
                p = state[R, C]
                q = p if (observed[R, C] < 0 and p >= 0) else -1
                if predicted[R, C] != q:
                    changed += 1
                    predicted[R, C] = q
    return changed


@njit(cache=True)
def coarse_cells_kernel(table, pool_lo, shift, f, lut, cells, width, observed, state, predicted, use_state, box):
    """:func:`coarse_window_kernel` on the coarse cells holding the fine ``cells`` (indices ``row *
    width + col``, e.g. an :class:`~pslam.agent.slam.occupancy_grid.ChangeLog`'s) instead of a
    window; ``box`` (int64[4]) receives the coarse ``r0, r1, c0, c1`` bounding them (empty: r1 = r0)."""
    mask = (1 << shift) - 1
    H, W = observed.shape
    R0, R1, C0, C1 = H, 0, W, 0
    for k in range(cells.shape[0]):
        R = (cells[k] // width) // f
        C = (cells[k] % width) // f
        if R >= H or C >= W:
            continue
        v = _block_state(table, pool_lo, shift, mask, f, lut, R, C)
        observed[R, C] = v
        if use_state:
            p = state[R, C]
            predicted[R, C] = p if (v < 0 and p >= 0) else -1
        R0, R1, C0, C1 = min(R0, R), max(R1, R + 1), min(C0, C), max(C1, C + 1)
    if R1 <= R0:
        R0, R1, C0, C1 = 0, 0, 0, 0
    box[0], box[1], box[2], box[3] = R0, R1, C0, C1


def coarse_full(grid, f: int, lut: np.ndarray):
    """``(observed, spec)``: the whole coarse observed map of ``grid``, as
    ``downsample_tristate(grid.tri_state(), f, grid.spec)``, without the dense fine raster: unknown
    everywhere, then :func:`coarse_window_kernel` over the bounding box of the tiles in use."""
    spec = grid.spec
    f = int(f)
    H, W = spec.height // f, spec.width // f
    out = np.full((H, W), -1, np.int8)
    table = grid.table
    used = table >= 0
    rows = np.flatnonzero(used.any(axis=1))
    if lut[128] != -1:                      # a never-observed cell is not unknown: every cell
        box = (0, H * f, 0, W * f)
    elif len(rows):
        cols = np.flatnonzero(used.any(axis=0))
        T = grid.store.tile_size
        box = (int(rows[0]) * T, (int(rows[-1]) + 1) * T, int(cols[0]) * T, (int(cols[-1]) + 1) * T)
    else:
        box = None
    if box is not None:
        r, c = coarse_slices(box, f, out.shape)
        coarse_window_kernel(table, grid.store.pool_lo, grid.store.shift, f, lut, r.start, r.stop, c.start,
                             c.stop, out, out, out, False)
    return out, GridSpec(spec.resolution * f, spec.origin_x, spec.origin_y, W, H)


def tristate_lut(occupied_q: int, free_q: int) -> np.ndarray:
    """Tri-state of each int8 log-odds value (index ``lo + 128``), as :meth:`OccupancyGrid.tri_state`."""
    lo = np.arange(-128, 128)
    out = np.full(256, -1, np.int8)
    out[lo > occupied_q] = 1
    out[lo < free_q] = 0
    return out


def changed_box(old: np.ndarray, new: np.ndarray):
    """Bounding ``(rows, cols)`` slices of the cells where ``old`` and ``new`` differ (None if none)."""
    d = old != new
    rows = np.flatnonzero(d.any(axis=1))
    if not len(rows):
        return None
    cols = np.flatnonzero(d.any(axis=0))
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


def bbox_union(a, b):
    """The bounding box of two ``(rows, cols)`` boxes (either may be empty)."""
    if b[0].stop <= b[0].start or b[1].stop <= b[1].start:
        return a
    if a[0].stop <= a[0].start or a[1].stop <= a[1].start:
        return b
    return (slice(min(a[0].start, b[0].start), max(a[0].stop, b[0].stop)),
            slice(min(a[1].start, b[1].start), max(a[1].stop, b[1].stop)))


def predictions_in_unknown(predictor, pred_spec, observed: np.ndarray, spec) -> np.ndarray:
    """The live predictions of ``predictor`` (None: none) in the unknown cells of ``observed``, -1
    elsewhere and wherever the predictor's raster ``pred_spec`` is not ``spec`` (the grid grew)."""
    predicted = np.full(observed.shape, -1, np.int8)
    if predictor is not None and pred_spec == spec:
        view = predictor.view(observed)
        unk = observed < 0
        predicted[unk] = view[unk]
    return predicted
