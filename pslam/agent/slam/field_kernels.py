"""numba kernels of the likelihood-field measurement model and the scan matcher.

They live in one module on purpose: numba's on-disk cache (``cache=True``) is invalidated per source
file, so a kernel that calls a kernel of another module could keep running a stale compiled copy of
it after an edit. See :mod:`pslam.agent.slam.measurement_model` and :mod:`pslam.agent.slam.scan_matching` for
the models they implement.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def evaluate_scan(table, pool_f, shift, origin_x, origin_y, res, inv_peak, pts, x, y, th,
                  z_hit, z_rand, want_grad, H, g):
    """Score endpoints ``pts`` (sensor frame) at pose (x, y, th) against one grid's field.

    ``F = 1 - exp(-v)`` of the bicubically interpolated, normalised kernel sum ``v`` (a lone straight
    wall gives F = 0.63 on the wall; thicker structure tends to 1 smoothly, with no flat plateau).
    Returns ``(cost, log_likelihood, n_good)`` with ``cost = sum (1 - F)^2``, the log-likelihood
    ``sum log(z_hit F + z_rand)`` and the number of endpoints with ``F > 0.3``. With ``want_grad``,
    ``H`` / ``g`` receive ``J^T J`` and ``J^T r`` of the residuals ``r = 1 - F`` w.r.t. (x, y, th).
    The per-point field read is written out in full (no helper calls: see occupancy_grid).
    """
    c = math.cos(th)
    s = math.sin(th)
    inv_res = 1.0 / res
    mask = (1 << shift) - 1
    th_n = table.shape[0]
    tw_n = table.shape[1]
    height = th_n << shift
    width = tw_n << shift
    cost = 0.0
    ll = 0.0
    n_good = 0
    h00 = h01 = h02 = h11 = h12 = h22 = 0.0
    g0 = g1 = g2 = 0.0
    for i in range(pts.shape[0]):
        px = pts[i, 0]
        py = pts[i, 1]
        wx = x + c * px - s * py
        wy = y + s * px + c * py
        u = (wx - origin_x) * inv_res - 0.5
        v = (wy - origin_y) * inv_res - 0.5
        c0 = int(math.floor(u))
        r0 = int(math.floor(v))
        ta = u - c0
        tb = v - r0
        raw = 0.0
        du = 0.0
        dv = 0.0
        if r0 >= 1 and c0 >= 1 and r0 + 2 < height and c0 + 2 < width:
            # cubic convolution (Keys, a = -0.5): reproduces quadratics, so the peak of the
            # sampled Gaussian is found to sub-cell precision (bilinear would snap it to a node)
            ta2 = ta * ta
            ta3 = ta2 * ta
            wx0 = 0.5 * (-ta3 + 2.0 * ta2 - ta)
            wx1 = 0.5 * (3.0 * ta3 - 5.0 * ta2 + 2.0)
            wx2 = 0.5 * (-3.0 * ta3 + 4.0 * ta2 + ta)
            wx3 = 0.5 * (ta3 - ta2)
            dx0 = 0.5 * (-3.0 * ta2 + 4.0 * ta - 1.0)
            dx1 = 0.5 * (9.0 * ta2 - 10.0 * ta)
            dx2 = 0.5 * (-9.0 * ta2 + 8.0 * ta + 1.0)
            dx3 = 0.5 * (3.0 * ta2 - 2.0 * ta)
            tb2 = tb * tb
            tb3 = tb2 * tb
            for ii in range(4):
                rr = r0 - 1 + ii
                if ii == 0:
                    wy = 0.5 * (-tb3 + 2.0 * tb2 - tb)
                    dy = 0.5 * (-3.0 * tb2 + 4.0 * tb - 1.0)
                elif ii == 1:
                    wy = 0.5 * (3.0 * tb3 - 5.0 * tb2 + 2.0)
                    dy = 0.5 * (9.0 * tb2 - 10.0 * tb)
                elif ii == 2:
                    wy = 0.5 * (-3.0 * tb3 + 4.0 * tb2 + tb)
                    dy = 0.5 * (-9.0 * tb2 + 8.0 * tb + 1.0)
                else:
                    wy = 0.5 * (tb3 - tb2)
                    dy = 0.5 * (3.0 * tb2 - 2.0 * tb)
                trow = rr >> shift
                rm = rr & mask
                cc = c0 - 1
                t = table[trow, cc >> shift]
                f0 = 0.0 if t < 0 else float(pool_f[t, rm, cc & mask])
                cc += 1
                t = table[trow, cc >> shift]
                f1 = 0.0 if t < 0 else float(pool_f[t, rm, cc & mask])
                cc += 1
                t = table[trow, cc >> shift]
                f2 = 0.0 if t < 0 else float(pool_f[t, rm, cc & mask])
                cc += 1
                t = table[trow, cc >> shift]
                f3 = 0.0 if t < 0 else float(pool_f[t, rm, cc & mask])
                rowv = wx0 * f0 + wx1 * f1 + wx2 * f2 + wx3 * f3
                raw += wy * rowv
                dv += dy * rowv
                du += wy * (dx0 * f0 + dx1 * f1 + dx2 * f2 + dx3 * f3)
            raw *= inv_peak
            if raw < 0.0:
                raw = 0.0
                du = 0.0
                dv = 0.0
        e = math.exp(-raw)
        f = 1.0 - e
        r = e
        cost += r * r
        ll += math.log(z_hit * f + z_rand)
        if f > 0.3:
            n_good += 1
        if want_grad and raw > 0.0:
            k = inv_peak * inv_res * e
            gx = du * k
            gy = dv * k
            j0 = -gx
            j1 = -gy
            j2 = -(gx * (-s * px - c * py) + gy * (c * px - s * py))
            h00 += j0 * j0
            h01 += j0 * j1
            h02 += j0 * j2
            h11 += j1 * j1
            h12 += j1 * j2
            h22 += j2 * j2
            g0 += j0 * r
            g1 += j1 * r
            g2 += j2 * r
    if want_grad:
        H[0, 0] = h00
        H[0, 1] = h01
        H[0, 2] = h02
        H[1, 0] = h01
        H[1, 1] = h11
        H[1, 2] = h12
        H[2, 0] = h02
        H[2, 1] = h12
        H[2, 2] = h22
        g[0] = g0
        g[1] = g1
        g[2] = g2
    return cost, ll, n_good


@njit(cache=True, nogil=True)
def scan_log_likelihood(table, pool_f, shift, origin_x, origin_y, res, inv_peak, pts, x, y, th,
                        z_hit, z_rand):
    """``(sum_i log(z_hit F(T z_i) + z_rand), number of endpoints with F > 0.3)``."""
    H = np.zeros((3, 3))
    g = np.zeros(3)
    cost, ll, n_good = evaluate_scan(table, pool_f, shift, origin_x, origin_y, res, inv_peak, pts,
                                     x, y, th, z_hit, z_rand, False, H, g)
    return ll, n_good


@njit(cache=True, nogil=True)
def solve_sym3(A, b, out):
    """``out = A^-1 b`` for a symmetric 3 x 3 ``A`` (its upper triangle is read) by the adjugate;
    False (``out`` untouched) when ``A`` is singular."""
    a00, a01, a02 = A[0, 0], A[0, 1], A[0, 2]
    a11, a12, a22 = A[1, 1], A[1, 2], A[2, 2]
    det = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)
    if abs(det) < 1e-300:
        return False
    i00 = (a11 * a22 - a12 * a12) / det
    i01 = (a02 * a12 - a01 * a22) / det
    i02 = (a01 * a12 - a02 * a11) / det
    i11 = (a00 * a22 - a02 * a02) / det
    i12 = (a02 * a01 - a00 * a12) / det
    i22 = (a00 * a11 - a01 * a01) / det
    out[0] = i00 * b[0] + i01 * b[1] + i02 * b[2]
    out[1] = i01 * b[0] + i11 * b[1] + i12 * b[2]
    out[2] = i02 * b[0] + i12 * b[1] + i22 * b[2]
    return True


@njit(cache=True, nogil=True)
def _total(table, pool_f, shift, ox, oy, res, inv_peak, pts, x, y, th, scan_w, mu, P, H, g):
    """E = scan_w * sum (1 - F)^2 + (x - mu)^T P (x - mu), with its Gauss-Newton H = scan_w J^T J + P
    and g = scan_w J^T r + P (x - mu) (half-gradient)."""
    cost, _, n_good = evaluate_scan(table, pool_f, shift, ox, oy, res, inv_peak, pts, x, y, th,
                                    0.95, 0.05, True, H, g)
    e0 = x - mu[0]
    e1 = y - mu[1]
    e2 = (th - mu[2] + math.pi) % (2.0 * math.pi) - math.pi      # wrap_angle, inlined for numba
    prior = 0.0
    for a in range(3):
        ea = e0 if a == 0 else (e1 if a == 1 else e2)
        acc = 0.0
        for b in range(3):
            eb = e0 if b == 0 else (e1 if b == 1 else e2)
            H[a, b] = scan_w * H[a, b] + P[a, b]
            acc += P[a, b] * eb
        g[a] = scan_w * g[a] + acc
        prior += ea * acc
    return scan_w * cost + prior, n_good


@njit(cache=True, nogil=True)
def lm_match(table, pool_f, shift, ox, oy, res, inv_peak, pts, x, y, th, max_iter, scan_w, mu, P,
             H_out, xy_tol=1e-3, rel_tol=1e-4):
    """Levenberg-Marquardt minimisation of ``scan_w * sum (1 - F)^2 + (x - mu)^T P (x - mu)`` from
    (x, y, th) (``P`` = 0 for pure scan matching). Stops after ``max_iter`` iterations, a step below
    ``xy_tol`` m (``xy_tol / 2`` rad) or a relative cost decrease below ``rel_tol``. Returns
    (x, y, th, cost, n_good, iterations); ``H_out`` receives the Gauss-Newton Hessian
    ``scan_w J^T J + P`` at the result."""
    H = np.zeros((3, 3))
    g = np.zeros(3)
    Ht = np.zeros((3, 3))
    gt = np.zeros(3)
    A = np.zeros((3, 3))
    d = np.zeros(3)
    cost, n_good = _total(table, pool_f, shift, ox, oy, res, inv_peak, pts, x, y, th, scan_w, mu, P,
                          H, g)
    lam = 0.1
    n_iter = 0
    for _ in range(max_iter):
        n_iter += 1
        for a in range(3):
            for b in range(3):
                A[a, b] = H[a, b]
            A[a, a] += lam * H[a, a] + 1e-9
        if not solve_sym3(A, g, d):
            break
        nx = x - d[0]
        ny = y - d[1]
        nth = th - d[2]
        ncost, ngood = _total(table, pool_f, shift, ox, oy, res, inv_peak, pts, nx, ny, nth, scan_w,
                              mu, P, Ht, gt)
        if ncost < cost:
            gain = cost - ncost
            x, y, th, cost, n_good = nx, ny, nth, ncost, ngood
            for a in range(3):
                g[a] = gt[a]
                for b in range(3):
                    H[a, b] = Ht[a, b]
            lam = max(lam * 0.5, 1e-7)
            # converged: sub-millimetre step, or a negligible decrease of the cost
            if (abs(d[0]) < xy_tol and abs(d[1]) < xy_tol and abs(d[2]) < 0.5 * xy_tol) \
                    or gain < rel_tol * cost:
                break
        else:
            lam *= 5.0
            if lam > 1e4:
                break
    for a in range(3):
        for b in range(3):
            H_out[a, b] = H[a, b]
    th = (th + math.pi) % (2.0 * math.pi) - math.pi      # wrap_angle, inlined for numba
    return x, y, th, cost, n_good, n_iter


@njit(cache=True, nogil=True)
def grid_search(table, pool_f, shift, ox, oy, res, inv_peak, pts, x, y, th, xy, xy_step, ang,
                ang_step, z_hit, z_rand):
    """Best (x, y, th) on a grid of shifts / rotations around the given pose (max log-likelihood)."""
    nxy = int(round(xy / xy_step))
    nth = int(round(ang / ang_step))
    best = -1e300
    bx, by, bth = x, y, th
    for k in range(-nth, nth + 1):
        t = th + k * ang_step
        for i in range(-nxy, nxy + 1):
            for j in range(-nxy, nxy + 1):
                cx = x + i * xy_step
                cy = y + j * xy_step
                ll, ng = scan_log_likelihood(table, pool_f, shift, ox, oy, res, inv_peak, pts,
                                             cx, cy, t, z_hit, z_rand)
                # prefer the smallest displacement among ties
                ll -= 1e-9 * (abs(i) + abs(j) + abs(k))
                if ll > best:
                    best = ll
                    bx, by, bth = cx, cy, t
    return bx, by, bth


@njit(cache=True, nogil=True)
def lm_match_many(tables, pool_f, shift, ox, oy, res, inv_peak, pts, starts, max_iter, scan_w, mus, Ps,
                  H_out, xy_tol, rel_tol):
    """:func:`lm_match` of one scan against ``n`` grids of one store (``tables`` ``(n, th, tw)``),
    grid ``i`` from ``starts[i]`` with prior ``mus[i]`` / ``Ps[i]``; returns ``(n, 5)`` rows
    ``(x, y, th, cost, n_good)``, ``H_out[i]`` the Hessians (one call for the particle set instead
    of ``n``)."""
    n = starts.shape[0]
    out = np.empty((n, 5))
    for i in range(n):
        x, y, th, cost, ng, _ = lm_match(tables[i], pool_f, shift, ox, oy, res, inv_peak, pts, starts[i, 0],
                                         starts[i, 1], starts[i, 2], max_iter, scan_w, mus[i], Ps[i], H_out[i],
                                         xy_tol, rel_tol)
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = th
        out[i, 3] = cost
        out[i, 4] = ng
    return out


@njit(cache=True, nogil=True)
def scan_log_likelihood_many(tables, pool_f, shift, origin_x, origin_y, res, inv_peak, pts, poses, z_hit, z_rand):
    """:func:`scan_log_likelihood` of one scan at ``poses[i]`` against grid ``i`` (``tables``
    ``(n, th, tw)``): ``(log_likelihoods (n,), n_good (n,))``."""
    n = poses.shape[0]
    ll = np.empty(n)
    good = np.empty(n)
    for i in range(n):
        a, b = scan_log_likelihood(tables[i], pool_f, shift, origin_x, origin_y, res, inv_peak, pts, poses[i, 0],
                                   poses[i, 1], poses[i, 2], z_hit, z_rand)
        ll[i] = a
        good[i] = b
    return ll, good
