"""numba kernels of the copy-on-write occupancy grid (:mod:`pslam.agent.slam.occupancy_grid`).

Tiles live in pools (log-odds, likelihood field, packed hit means) indexed by a tile table; a tile
shared by several grids is copied before its first write (:func:`_writable`). The kernels write
only cells whose value changes, so saturated cells never copy a tile.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

## Performance note: in numba, every call of a helper that takes arrays costs ~10-50 ns (reference
# counting of the array arguments), even when inlined. The per-cell fast paths below are therefore
# written out in full; helpers are only called on slow paths (copy-on-write, kernel stamps).


@njit(cache=True, nogil=True)
def _writable(table, tr, tc, pool_lo, pool_f, pool_h, refcount, free_stack, free_top):
    """Tile index at table[tr, tc] that this grid may write (allocating / copying); -1 if the pool
    is exhausted."""
    t = table[tr, tc]
    if t >= 0 and refcount[t] == 1:
        return t
    top = free_top[0]
    if top == 0:
        return -1
    top -= 1
    n = free_stack[top]
    free_top[0] = top
    T = pool_lo.shape[1]
    if t >= 0:
        for i in range(T):
            for j in range(T):
                pool_lo[n, i, j] = pool_lo[t, i, j]
                pool_f[n, i, j] = pool_f[t, i, j]
                pool_h[n, i, j] = pool_h[t, i, j]
        refcount[t] -= 1
    else:
        for i in range(T):
            for j in range(T):
                pool_lo[n, i, j] = 0
                pool_f[n, i, j] = 0
                pool_h[n, i, j] = 0
    refcount[n] = 1
    table[tr, tc] = n
    return n


@njit(cache=True, nogil=True)
def _stamp(table, row, col, sign, qx, qy, ktab, shift, height, width, pool_lo, pool_f, pool_h,
           refcount, free_stack, free_top):
    """Add (sign > 0) or remove the field kernel centred ``(qx, qy)`` sixteenths of a cell from
    the centre of cell (row, col). ``ktab[q + 8, i]`` is the 1-D kernel (x256) for offset q/16."""
    mask = (1 << shift) - 1
    rad = ktab.shape[1] // 2
    for i in range(-rad, rad + 1):
        rr = row + i
        if rr < 0 or rr >= height:
            continue
        ky = ktab[qy + 8, i + rad]
        if ky == 0:
            continue
        for j in range(-rad, rad + 1):
            cc = col + j
            if cc < 0 or cc >= width:
                continue
            k = (ktab[qx + 8, j + rad] * ky) >> 6
            if k == 0:
                continue
            tr = rr >> shift
            tc = cc >> shift
            t = table[tr, tc]
            if t < 0 or refcount[t] != 1:
                t = _writable(table, tr, tc, pool_lo, pool_f, pool_h, refcount, free_stack, free_top)
                if t < 0:
                    return False
            v = np.int32(pool_f[t, rr & mask, cc & mask])
            if sign > 0:
                v += k
                if v > 65535:
                    v = 65535
            else:
                v -= k
                if v < 0:
                    v = 0
            pool_f[t, rr & mask, cc & mask] = v
    return True


@njit(cache=True, nogil=True)
def integrate_scan_kernel(table, pool_lo, pool_f, pool_h, refcount, free_stack, free_top, ktab,
                          shift, origin_x, origin_y, res, px, py, pth, ranges, angles,
                          max_range, min_range, usable_range, lo_free, lo_occ, lo_min, lo_max,
                          lo_field, hit_margin, max_hits, lut, changed, n_changed):
    """Integrate one scan taken from sensor pose (px, py, pth). Returns False if the tile pool ran out.

    Change log: each cell whose class ``lut[log-odds + 128]`` (e.g. the tri-state) the scan changes
    is counted in ``n_changed[0]`` and, while there is room, its index ``row * width + col`` stored
    in ``changed``; a ``changed`` of length 0 logs nothing (``lut`` is then not read)."""
    height = table.shape[0] << shift
    width = table.shape[1] << shift
    mask = (1 << shift) - 1
    inv = 1.0 / res
    fx = (px - origin_x) * inv
    fy = (py - origin_y) * inv
    c0 = int(math.floor(fx))
    r0 = int(math.floor(fy))
    ok = True
    for b in range(ranges.shape[0]):
        rng = ranges[b]
        if not (rng >= min_range):  # also catches NaN
            continue
        hit = True
        if rng >= max_range or rng > usable_range:
            # no return: free up to the lidar's range; a hit beyond usable_range: free up to it
            rng = min(usable_range, max_range)
            hit = False
        a = pth + angles[b]
        ex = fx + rng * math.cos(a) * inv
        ey = fy + rng * math.sin(a) * inv
        c1 = int(math.floor(ex))
        r1 = int(math.floor(ey))
        # Bresenham from (r0, c0) to (r1, c1): n steps, then the endpoint cell
        dc = abs(c1 - c0)
        dr = abs(r1 - r0)
        sc = 1 if c1 > c0 else -1
        sr = 1 if r1 > r0 else -1
        err = dc - dr
        c = c0
        r = r0
        n = max(dc, dr)
        n_free = max(n - hit_margin, 0) if hit else n
        for k in range(n + 1):
            is_hit = False
            if k == n:
                r = r1
                c = c1
                delta = lo_occ if hit else lo_free
                is_hit = hit
            elif k < n_free:
                delta = lo_free
            else:
                delta = 0
            if delta != 0 and 0 <= r < height and 0 <= c < width:
                tr = r >> shift
                tc = c >> shift
                rr = r & mask
                cc = c & mask
                t = table[tr, tc]
                v = np.int32(0) if t < 0 else np.int32(pool_lo[t, rr, cc])
                nv = v + delta
                if nv < lo_min:
                    nv = lo_min
                elif nv > lo_max:
                    nv = lo_max
                nh = 0
                if is_hit and t >= 0:
                    nh = np.int32(pool_h[t, rr, cc]) & 15
                update_mean = is_hit and nh < max_hits
                if nv != v or update_mean:  # saturated cells need neither a write nor a copy
                    if t < 0 or refcount[t] != 1:
                        t = _writable(table, tr, tc, pool_lo, pool_f, pool_h, refcount,
                                      free_stack, free_top)
                    if t < 0:
                        ok = False
                    else:
                        hv = np.int32(pool_h[t, rr, cc])
                        mx = ((hv >> 4) & 63) - 32
                        my = ((hv >> 10) & 63) - 32
                        was = v > lo_field
                        now = nv > lo_field
                        nmx = mx
                        nmy = my
                        if update_mean:
                            # running mean of the hit position inside the cell, 1/64 cell units
                            qx = int(round((ex - c1 - 0.5) * 64.0))
                            qy = int(round((ey - r1 - 0.5) * 64.0))
                            qx = min(max(qx, -32), 31)
                            qy = min(max(qy, -32), 31)
                            nmx = mx + int(round((qx - mx) / (nh + 1.0)))
                            nmy = my + int(round((qy - my) / (nh + 1.0)))
                            pool_h[t, rr, cc] = (nh + 1) | ((nmx + 32) << 4) | ((nmy + 32) << 10)
                        pool_lo[t, rr, cc] = nv
                        if changed.shape[0] > 0 and lut[v + 128] != lut[nv + 128]:
                            k_ch = n_changed[0]
                            if k_ch < changed.shape[0]:
                                changed[k_ch] = r * width + c
                            n_changed[0] = k_ch + 1
                        # keep the field = kernels at the (1/16-cell) mean hit of occupied cells
                        ox = (mx + 2) >> 2
                        oy = (my + 2) >> 2
                        nox = (nmx + 2) >> 2
                        noy = (nmy + 2) >> 2
                        if was and (not now or nox != ox or noy != oy):
                            if not _stamp(table, r, c, -1, ox, oy, ktab, shift, height, width,
                                          pool_lo, pool_f, pool_h, refcount, free_stack, free_top):
                                ok = False
                        if now and (not was or nox != ox or noy != oy):
                            if not _stamp(table, r, c, 1, nox, noy, ktab, shift, height, width,
                                          pool_lo, pool_f, pool_h, refcount, free_stack, free_top):
                                ok = False
            e2 = 2 * err
            if e2 > -dr:
                err -= dr
                c += sc
            if e2 < dc:
                err += dc
                r += sr
    return ok


@njit(cache=True, nogil=True)
def read_cells_kernel(table, pool, shift, rows, cols, out):
    """Gather ``pool`` values at cells (rows, cols); missing tiles / outside give 0."""
    mask = (1 << shift) - 1
    th = table.shape[0]
    tw = table.shape[1]
    for i in range(rows.shape[0]):
        r = rows[i]
        c = cols[i]
        tr = r >> shift
        tc = c >> shift
        if r < 0 or c < 0 or tr >= th or tc >= tw:
            out[i] = 0
            continue
        t = table[tr, tc]
        out[i] = 0 if t < 0 else pool[t, r & mask, c & mask]


# --------------------------------------------------------------------------------------------


def field_kernel_table(sigma_cells: float, radius_sigmas: float = 2.5) -> np.ndarray:
    """1-D Gaussian kernels (x256, int32) for centre offsets q/16 cell, q = -8..8: shape
    ``(17, 2 rad + 1)``, ``rad = ceil(radius_sigmas * sigma + 0.5)``. The 2-D stamp is ``(kx * ky) >> 6``
    (peak 1024), so adding and removing a stamp are exact integer inverses."""
    rad = max(1, int(math.ceil(radius_sigmas * sigma_cells + 0.5)))
    d = np.arange(-rad, rad + 1, dtype=np.float64)
    q = np.arange(-8, 9, dtype=np.float64)[:, None] / 16.0
    k = np.round(256.0 * np.exp(-0.5 * (d[None, :] - q) ** 2 / sigma_cells ** 2))
    return k.astype(np.int32)
