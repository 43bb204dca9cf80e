"""numba kernels of the exact ray caster (:class:`pslam.sim.lidar.RayCaster`).

A uniform acceleration grid lists every wall piece (CSR arrays) in each cell it touches
(:func:`_build_grid`); each ray walks the cells it crosses (Amanatides–Woo DDA, :func:`_cast_ray`)
and tests the pieces listed there. Hit rules for degenerate cases are in :mod:`pslam.sim.lidar`.
"""
from __future__ import annotations

import math

import numba
import numpy as np

#: Tolerance on the segment parameter u (fraction of the piece's length) for endpoint hits.
U_EPS = 1e-9


@numba.njit(cache=True, error_model="numpy")
def _seg_touches_box(x1, y1, x2, y2, bx0, by0, bx1, by1):
    """Whether segment (x1,y1)-(x2,y2) meets the closed box [bx0,bx1]×[by0,by1]."""
    if max(x1, x2) < bx0 or min(x1, x2) > bx1 or max(y1, y2) < by0 or min(y1, y2) > by1:
        return False
    ex = x2 - x1
    ey = y2 - y1
    c0 = ex * (by0 - y1) - ey * (bx0 - x1)
    c1 = ex * (by0 - y1) - ey * (bx1 - x1)
    c2 = ex * (by1 - y1) - ey * (bx0 - x1)
    c3 = ex * (by1 - y1) - ey * (bx1 - x1)
    if c0 > 0 and c1 > 0 and c2 > 0 and c3 > 0:
        return False
    if c0 < 0 and c1 < 0 and c2 < 0 and c3 < 0:
        return False
    return True


@numba.njit(cache=True, error_model="numpy")
def _grid_pass(segs, gx0, gy0, h, nx, ny, eps, fill_mode, counts, fill, cell_idx, cell_seg):
    """One pass over the segments: count (``fill_mode`` False) or store their cell entries."""
    for s in range(segs.shape[0]):
        x1, y1, x2, y2 = segs[s, 0], segs[s, 1], segs[s, 2], segs[s, 3]
        i0 = max(int(math.floor((min(x1, x2) - eps - gx0) / h)), 0)
        i1 = min(int(math.floor((max(x1, x2) + eps - gx0) / h)), nx - 1)
        j0 = max(int(math.floor((min(y1, y2) - eps - gy0) / h)), 0)
        j1 = min(int(math.floor((max(y1, y2) + eps - gy0) / h)), ny - 1)
        for j in range(j0, j1 + 1):
            by0 = gy0 + j * h - eps
            by1 = gy0 + (j + 1) * h + eps
            for i in range(i0, i1 + 1):
                bx0 = gx0 + i * h - eps
                bx1 = gx0 + (i + 1) * h + eps
                if _seg_touches_box(x1, y1, x2, y2, bx0, by0, bx1, by1):
                    c = j * nx + i
                    if not fill_mode:
                        counts[c + 1] += 1
                    else:
                        k = fill[c]
                        cell_idx[k] = s
                        cell_seg[k, 0] = x1
                        cell_seg[k, 1] = y1
                        cell_seg[k, 2] = x2 - x1
                        cell_seg[k, 3] = y2 - y1
                        fill[c] = k + 1


def _build_grid(segs, gx0, gy0, h, nx, ny, eps):
    """CSR lists of the segments touching each (eps-enlarged) cell; cell id = iy * nx + ix.

    Returns ``(cell_start (nx*ny+1,) int64, cell_idx (K,) int32, cell_seg (K,4) float64)`` where
    ``cell_seg`` rows are ``[x1, y1, x2-x1, y2-y1]`` of ``cell_idx`` (stored per cell for locality).
    """
    counts = np.zeros(nx * ny + 1, np.int64)
    no_idx = np.empty(0, np.int32)
    no_seg = np.empty((0, 4), np.float64)
    _grid_pass(segs, gx0, gy0, h, nx, ny, eps, False, counts, counts, no_idx, no_seg)
    np.cumsum(counts, out=counts)
    cell_idx = np.empty(counts[-1], np.int32)
    cell_seg = np.empty((counts[-1], 4), np.float64)
    fill = counts[:-1].copy()
    _grid_pass(segs, gx0, gy0, h, nx, ny, eps, True, counts, fill, cell_idx, cell_seg)
    return counts, cell_idx, cell_seg


@numba.njit(cache=True, error_model="numpy", inline="always")
def _hit_t(ox, oy, dx, dy, px, py, ex, ey):
    """Ray parameter (distance for a unit direction) at which ray o + t d meets segment p + u e; inf if none."""
    wx = px - ox
    wy = py - oy
    denom = dx * ey - dy * ex
    if denom != 0.0:
        # u = un / denom in [-U_EPS, 1 + U_EPS] and t = tn / denom >= 0, tested without dividing
        un = wx * dy - wy * dx
        tn = wx * ey - wy * ex
        if denom > 0.0:
            if un < -U_EPS * denom or un > (1.0 + U_EPS) * denom or tn < 0.0:
                return np.inf
        else:
            if un > -U_EPS * denom or un < (1.0 + U_EPS) * denom or tn > 0.0:
                return np.inf
        return tn / denom + 0.0  # -0.0 -> +0.0
    # parallel: a hit only when exactly collinear, at the nearer endpoint
    if wx * dy - wy * dx != 0.0:
        return np.inf
    t0 = wx * dx + wy * dy
    t1 = (wx + ex) * dx + (wy + ey) * dy
    lo = min(t0, t1)
    hi = max(t0, t1)
    if hi < 0.0:
        return np.inf
    return max(lo, 0.0)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _cast_ray(ox, oy, dx, dy, max_range, gx0, gy0, h, nx, ny, cell_start, cell_idx, cell_seg):
    """Nearest hit ``(t, segment index)`` of the ray o + t d (|d| = 1) within max_range; (inf, -1) if none."""
    best_t = np.inf
    best_i = -1
    gx1 = gx0 + nx * h
    gy1 = gy0 + ny * h
    # clip the ray to the grid box (slab test)
    t_in = 0.0
    t_out = max_range
    inv_dx = 1.0 / dx if dx != 0.0 else np.inf
    inv_dy = 1.0 / dy if dy != 0.0 else np.inf
    if dx != 0.0:
        ta = (gx0 - ox) * inv_dx
        tb = (gx1 - ox) * inv_dx
        t_in = max(t_in, min(ta, tb))
        t_out = min(t_out, max(ta, tb))
    elif ox < gx0 or ox > gx1:
        return best_t, best_i
    if dy != 0.0:
        ta = (gy0 - oy) * inv_dy
        tb = (gy1 - oy) * inv_dy
        t_in = max(t_in, min(ta, tb))
        t_out = min(t_out, max(ta, tb))
    elif oy < gy0 or oy > gy1:
        return best_t, best_i
    if t_in > t_out:
        return best_t, best_i
    inv_h = 1.0 / h
    ix = int(math.floor((ox + t_in * dx - gx0) * inv_h))
    iy = int(math.floor((oy + t_in * dy - gy0) * inv_h))
    ix = min(max(ix, 0), nx - 1)
    iy = min(max(iy, 0), ny - 1)
    step_x = 1 if dx > 0.0 else -1
    step_y = 1 if dy > 0.0 else -1
    # x (y) of the cell border the ray crosses next, relative to the grid origin, in cells
    off_x = 1 if dx > 0.0 else 0
    off_y = 1 if dy > 0.0 else 0
    while True:
        # t at which the ray leaves the current cell (recomputed each step: no drift)
        tx = (gx0 + (ix + off_x) * h - ox) * inv_dx if dx != 0.0 else np.inf
        ty = (gy0 + (iy + off_y) * h - oy) * inv_dy if dy != 0.0 else np.inf
        c = iy * nx + ix
        for k in range(cell_start[c], cell_start[c + 1]):
            t = _hit_t(ox, oy, dx, dy, cell_seg[4 * k], cell_seg[4 * k + 1], cell_seg[4 * k + 2], cell_seg[4 * k + 3])
            if t < best_t or (t == best_t and t < np.inf and cell_idx[k] < best_i):
                best_t = t
                best_i = cell_idx[k]
        t_exit = min(tx, ty)
        if best_t <= t_exit or t_exit >= max_range:
            break
        if tx < ty:
            ix += step_x
            if ix < 0 or ix >= nx:
                break
        else:
            iy += step_y
            if iy < 0 or iy >= ny:
                break
    if best_t > max_range:
        return np.inf, -1
    return best_t, best_i


@numba.njit(cache=True, error_model="numpy")
def _cast_fan(ox, oy, angles, max_range, gx0, gy0, h, nx, ny, cell_start, cell_idx, cell_seg, dist, seg):
    for b in range(angles.shape[0]):
        t, i = _cast_ray(ox, oy, math.cos(angles[b]), math.sin(angles[b]), max_range,
                         gx0, gy0, h, nx, ny, cell_start, cell_idx, cell_seg)
        dist[b] = t
        seg[b] = i


@numba.njit(cache=True, error_model="numpy")
def _cast_fans(origins, angles, max_range, gx0, gy0, h, nx, ny, cell_start, cell_idx, cell_seg, dist, seg):
    for m in range(origins.shape[0]):
        ox = origins[m, 0]
        oy = origins[m, 1]
        for b in range(angles.shape[1]):
            t, i = _cast_ray(ox, oy, math.cos(angles[m, b]), math.sin(angles[m, b]), max_range,
                             gx0, gy0, h, nx, ny, cell_start, cell_idx, cell_seg)
            dist[m, b] = t
            seg[m, b] = i


@numba.njit(cache=True, error_model="numpy")
def _scan_kernel(ox, oy, theta, beam_cos, beam_sin, range_max, gx0, gy0, h, nx, ny, cell_start, cell_idx, cell_seg,
                 seg_colors, noisy, normals, uniforms, noise_std, dropout_prob, range_min, hit_max,
                 true_out, seg_out, ranges_out, colors_out):
    """Cast one scan and turn true ranges into readings (see the module docstring)."""
    rmax32 = np.float32(range_max)
    ct = math.cos(theta)
    st = math.sin(theta)
    for b in range(beam_cos.shape[0]):
        # direction theta + beam angle, by rotating the precomputed beam direction
        dx = ct * beam_cos[b] - st * beam_sin[b]
        dy = st * beam_cos[b] + ct * beam_sin[b]
        t, i = _cast_ray(ox, oy, dx, dy, range_max,
                         gx0, gy0, h, nx, ny, cell_start, cell_idx, cell_seg)
        true_out[b] = t
        seg_out[b] = i
        r = t
        if noisy:
            if uniforms[b] < dropout_prob:
                r = 0.0
            elif i >= 0:
                r = t + noise_std * normals[b]
        if i < 0 and r != 0.0:
            ranges_out[b] = rmax32
            colors_out[b, 0] = 0
            colors_out[b, 1] = 0
            colors_out[b, 2] = 0
        elif r < range_min:
            ranges_out[b] = 0.0
            colors_out[b, 0] = 0
            colors_out[b, 1] = 0
            colors_out[b, 2] = 0
        else:
            ranges_out[b] = np.float32(min(r, hit_max))
            colors_out[b, 0] = seg_colors[i, 0]
            colors_out[b, 1] = seg_colors[i, 1]
            colors_out[b, 2] = seg_colors[i, 2]
