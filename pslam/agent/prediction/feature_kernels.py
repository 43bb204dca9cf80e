"""Kernels of the feature extraction (:mod:`pslam.agent.prediction.features`). Cell coordinates
``x = col``, ``y = row``.

* :func:`wall_segments`: the merge-and-refit loop over the Hough pieces, in numba (the numpy loop it
  replaced spent ~3/4 of the extraction in per-piece overhead). Its sums run in another order than
  numpy's pairwise ones, so segment end points can differ from that loop's in the last bits
  (measured: at most 3e-14 cells over 131 maps of explorations, the same segments everywhere);
  ``tests/agent/prediction/test_fast_paths.py`` keeps the numpy loop as the reference.
* :func:`box_pairs`: a superset of the segment pairs that can meet at a corner (a sweep over their
  bounding boxes), which the exact test then runs on, so the work follows the candidates instead
  of all segment pairs.
"""
from __future__ import annotations

import numpy as np
from numba import njit


def box_pairs(lines, grow: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``i < j`` of the segments of ``lines`` (:class:`~pslam.agent.prediction.features.Lines`)
    whose bounding boxes, grown by ``grow`` cells, overlap, in the
    order of ``np.triu_indices`` (a superset of the pairs that can meet within the corner
    tolerance): a sweep over the boxes sorted by their low x, so the work follows the overlapping
    pairs, not all ``n²``."""
    lo = np.minimum(lines.p0, lines.p1) - grow
    hi = np.maximum(lines.p0, lines.p1) + grow
    order = np.argsort(lo[:, 0], kind="stable")
    lox = lo[order, 0]
    end = np.searchsorted(lox, hi[order, 0], side="right")          # boxes starting before this one ends
    start = np.arange(1, len(order) + 1)
    count = np.maximum(end - start, 0)
    pa = np.repeat(np.arange(len(order)), count)
    pb = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count) + np.repeat(start, count)
    a, b = order[pa], order[pb]
    keep = (lo[a, 1] <= hi[b, 1]) & (lo[b, 1] <= hi[a, 1])
    i, j = np.minimum(a[keep], b[keep]), np.maximum(a[keep], b[keep])
    k = np.lexsort((j, i))
    return i[k], j[k]


@njit(cache=True)
def _pca(px, py, idx, k):
    """Centroid ``(mx, my)`` and principal direction angle of the points ``idx[:k]``: with the
    scatter ``sxx, syy, sxy`` about the centroid, ``½ atan2(2 sxy, sxx − syy)`` (the closed form of
    the 2×2 eigenproblem)."""
    sx = 0.0
    sy = 0.0
    for t in range(k):
        sx += px[idx[t]]
        sy += py[idx[t]]
    mx = sx / k
    my = sy / k
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for t in range(k):
        dx = px[idx[t]] - mx
        dy = py[idx[t]] - my
        sxx += dx * dx
        syy += dy * dy
        sxy += dx * dy
    return mx, my, 0.5 * np.arctan2(2.0 * sxy, sxx - syy)


@njit(cache=True)
def _robust_fit(px, py, run, mx, my, a, tol, iters, sel, nxt):
    """Total-least-squares line through the points ``run``, refitted ``iters`` times on the points
    within ``tol`` of the previous fit (seed: centroid ``(mx, my)``, direction angle ``a``), so that
    the first cells of a perpendicular wall inside the merge band at a corner do not tilt a short
    segment. Returns ``(mx, my, dx, dy)``; ``sel`` / ``nxt``: scratch of ``len(run)``."""
    dx, dy = np.cos(a), np.sin(a)
    k = 0
    for t in range(run.shape[0]):
        i = run[t]
        if abs((px[i] - mx) * -dy + (py[i] - my) * dx) <= tol:
            sel[k] = i
            k += 1
    if k < 3:
        return mx, my, dx, dy
    mx, my, a = _pca(px, py, sel, k)
    dx, dy = np.cos(a), np.sin(a)
    for _ in range(iters):
        k2 = 0
        same = True
        for t in range(run.shape[0]):
            i = run[t]
            if abs((px[i] - mx) * -dy + (py[i] - my) * dx) <= tol:
                if k2 >= k or sel[k2] != i:
                    same = False
                nxt[k2] = i
                k2 += 1
        if k2 < 3 or (same and k2 == k):      # the same cells would give the same fit again
            break
        k = k2
        sel[:k] = nxt[:k]
        mx, my, a = _pca(px, py, sel, k)
        dx, dy = np.cos(a), np.sin(a)
    return mx, my, dx, dy


@njit(cache=True)
def wall_segments(px, py, a0, a1, ang, mid, tol_a, offset, min_length, max_gap, fit_tol, fit_iters):
    """The merge-and-refit loop of :func:`~pslam.agent.prediction.features.extract_lines` over the
    Hough pieces ``a0 → a1`` (cells, ``(n, 2)``, longest first; direction ``ang`` in [0, π), midpoints
    ``mid``) and the occupied cells ``(px, py)``. For each piece not yet in a group: the unassigned
    pieces within ``tol_a`` rad and ``offset + 1`` cells of its line join it; the cells within
    ``offset`` of that line are fitted (PCA), the cells within ``offset`` of the fit are ordered
    along it and split at gaps > ``max_gap``; each run of ≥ ``min_length`` cells not already > 80 %
    explained by an accepted segment gives a segment between the extreme projections of its cells
    on their robust fit (``fit_tol``, ``fit_iters``). Returns ``(p0, p1, support)``."""
    n = ang.shape[0]
    N = px.shape[0]
    assigned = np.zeros(n, np.bool_)
    covered = np.zeros(N, np.bool_)
    band = np.empty(N, np.int64)
    s = np.empty(N)
    sel = np.empty(N, np.int64)
    nxt = np.empty(N, np.int64)
    p0 = np.empty((max(N, 1), 2))
    p1 = np.empty((max(N, 1), 2))
    sup = np.empty(max(N, 1), np.int64)
    m_out = 0
    half_pi = np.pi / 2
    for i in range(n):                    # pieces, longest first
        if assigned[i]:
            continue
        ni0, ni1 = -np.sin(ang[i]), np.cos(ang[i])
        rho = ni0 * mid[i, 0] + ni1 * mid[i, 1]
        for j in range(n):
            if assigned[j]:
                continue
            dang = abs(((ang[j] - ang[i]) + half_pi) % np.pi - half_pi)
            off0 = abs(a0[j, 0] * ni0 + a0[j, 1] * ni1 - rho)
            off1 = abs(a1[j, 0] * ni0 + a1[j, 1] * ni1 - rho)
            if dang <= tol_a and off0 <= offset + 1.0 and off1 <= offset + 1.0:
                assigned[j] = True
        k = 0
        for t in range(N):                # the wall band of the piece's line
            if abs(px[t] * ni0 + py[t] * ni1 - rho) <= offset:
                band[k] = t
                k += 1
        if k < min_length:
            continue
        mx, my, a = _pca(px, py, band, k)
        dx, dy = np.cos(a), np.sin(a)
        k = 0
        for t in range(N):                # the band around the fitted line
            if abs((px[t] - mx) * -dy + (py[t] - my) * dx) <= offset:
                band[k] = t
                k += 1
        for t in range(k):
            s[t] = (px[band[t]] - mx) * dx + (py[band[t]] - my) * dy
        o = np.argsort(s[:k], kind="mergesort")
        idx = band[:k][o]
        ss = s[:k][o]
        first = 0
        for t in range(k):                # runs split at gaps
            if t + 1 < k and ss[t + 1] - ss[t] <= max_gap:
                continue
            last = t
            a_, b_ = first, last
            first = t + 1
            if ss[b_] - ss[a_] + 1.0 < min_length:
                continue
            run = idx[a_:b_ + 1]
            seen = 0
            for r in run:
                seen += covered[r]
            if seen * 5 > 4 * run.shape[0]:          # > 80 % explained: a wall seen again
                continue
            fx, fy, ex, ey = _robust_fit(px, py, run, mx, my, a, fit_tol, fit_iters, sel, nxt)
            lo = np.inf
            hi = -np.inf
            for r in run:
                v = (px[r] - fx) * ex + (py[r] - fy) * ey
                lo = min(lo, v)
                hi = max(hi, v)
            p0[m_out, 0], p0[m_out, 1] = fx + lo * ex, fy + lo * ey
            p1[m_out, 0], p1[m_out, 1] = fx + hi * ex, fy + hi * ey
            sup[m_out] = run.shape[0]
            m_out += 1
            for r in run:
                covered[r] = True
    return p0[:m_out].copy(), p1[:m_out].copy(), sup[:m_out].copy()
