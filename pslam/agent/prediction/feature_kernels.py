"""Search kernels of the feature extraction (:mod:`pslam.agent.prediction.features`): cheap
supersets that the exact tests then run on, so the extraction's results stay bit for bit those of
testing everything, while the work follows the candidates instead of every cell or segment pair.
Cell coordinates ``x = col``, ``y = row``."""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def near_line(px, py, n0, n1, c, tol):
    """Indices (ascending) of the points ``(px, py)`` within ``tol`` of the line ``x n0 + y n1 = c``,
    plus a margin far above rounding: a superset of the cells numpy's band test keeps, which then
    runs on these only (row by row the same floating-point result as on all cells)."""
    out = np.empty(px.shape[0], np.int64)
    k = 0
    t = tol + 1e-6
    for i in range(px.shape[0]):
        if abs(px[i] * n0 + py[i] * n1 - c) <= t:
            out[k] = i
            k += 1
    return out[:k]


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
