"""The numba kernel of :func:`~pslam.agent.prediction.similarity.score_transforms`.

For every rigid transform ``q = R(θ_k) p + t_k`` (cell coordinates ``p = (x, y) = (col, row)``)
and every target cell that can count (known, or predictable unknown), the reference cell is
``(floor(q_y + 0.5), floor(q_x + 0.5))`` with ``q_x = (c·x − s·y) + t_x`` and
``q_y = (s·x + c·y) + t_y`` evaluated in this order (bit for bit
:func:`~pslam.agent.prediction.similarity.sample_transformed`); transforms in a row with the same
θ share ``R p``. The pair (target code, reference code) of
:func:`~pslam.agent.prediction.similarity.cell_codes` adds to the eight counts of
:data:`~pslam.agent.prediction.similarity.COUNT_FIELDS` through a table of packed increments
(16-bit fields of two int64s, so at most :data:`MAX_CELLS` cells per kernel call).

**Early stop for the search** (exact). The target's occupied cells are visited first: after them
``I`` and ``Σ J(S)`` are final and ``Σ J(C̃) ≥ I``, so ``Ψ = 2I / (Σ J(S) + Σ J(C̃)) ≤ 2I / (Σ J(S)
+ I)`` (correctly rounded division is monotonic, so the bound holds for the floating-point values
too), and the gain is at most the number of predictable target cells. A transform whose
``Σ J(S)`` is below ``need_js`` (it fails the acceptance tests) or whose bound on the search key
``Ψ·1e6 + gain·1e-3`` is below ``beat_key`` (it cannot be the registration's result) is not counted
further and is flagged, so the registration can drop it. The target's other known cells come
next: after them Ψ itself is final (only ``gain`` / ``gain_occ`` count the predictable unknown
cells), so the key is tested again with the exact Ψ (the expression of
:func:`~pslam.agent.prediction.similarity.psi_from_counts`) before the unknown cells; every row
not flagged is counted in full.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Cell code bits: known, occupied, an occupied cell within one cell (Chebyshev).
KNOWN_BIT, OCC_BIT, NEAR_BIT = 1, 2, 4
# columns of the counts, as similarity.COUNT_FIELDS
_I, _JS, _JC, _OVERLAP, _GAIN, _GAIN_OCC, _NEAR_S, _NEAR_C = range(8)
MAX_CELLS = (1 << 16) - 1   # target cells per kernel call (16-bit count fields)


def _count_table() -> np.ndarray:
    """``(64, 2)`` int64: at row ``t << 3 | r`` (target code ``t`` — without the known bit, a
    predictable unknown cell —, reference code ``r``), the increments of the 8 counts packed as
    16-bit fields, counts 0-3 in column 0 and 4-7 in column 1."""
    lut = np.zeros((64, 2), np.int64)
    for t in range(8):
        for r in range(8):
            if not r & KNOWN_BIT:            # unknown reference: the cell counts nowhere
                continue
            ro, rn = int(bool(r & OCC_BIT)), int(bool(r & NEAR_BIT))
            c = [0] * 8
            if t & KNOWN_BIT:                # in M
                c[_OVERLAP] = 1
                if t & OCC_BIT:
                    c[_JS], c[_I], c[_NEAR_S] = 1, ro, rn
                if ro:
                    c[_JC], c[_NEAR_C] = 1, int(bool(t & NEAR_BIT))
            else:                            # predictable unknown target cell
                c[_GAIN], c[_GAIN_OCC] = 1, ro
            for f in range(8):
                lut[t << 3 | r, f // 4] += c[f] << (16 * (f % 4))
    return lut


_COUNT_TABLE = _count_table()


@njit(cache=True, inline="always")
def _count_cells(codes, u, v, tcodes, lut, txk, tyk, m0, m1, a0, a1):
    """The packed counts ``(a0, a1)`` plus those of rotated cells ``m0 .. m1-1`` (``u``, ``v``)
    shifted by ``(txk, tyk)``: each cell's code pair looked up in ``lut``."""
    H, W = codes.shape
    for m in range(m0, m1):
        qc = int(math.floor(u[m] + txk + 0.5))
        qr = int(math.floor(v[m] + tyk + 0.5))
        r = 0
        if qr >= 0 and qr < H and qc >= 0 and qc < W:
            r = codes[qr, qc]
        i = (tcodes[m] << 3) | r
        a0 += lut[i, 0]
        a1 += lut[i, 1]
    return a0, a1


@njit(cache=True)
def _kernel(codes, xs, ys, tcodes, n_occ, n_known, starts, cs, sn, tx, ty, lut, need_js, beat_key, n_pred,
            out, skipped):
    """Adds the counts of every transform to ``out``; transforms ``starts[g] .. starts[g+1]-1``
    share a rotation; the first ``n_occ`` cells are the target's occupied ones, the first
    ``n_known`` its known ones; early stop and ``skipped`` as in the module docstring."""
    n = xs.shape[0]
    n_occ = min(n_occ, n)
    n_known = min(max(n_known, n_occ), n)
    u = np.empty(n)
    v = np.empty(n)
    for g in range(starts.shape[0] - 1):
        k0 = starts[g]
        c = cs[k0]
        s = sn[k0]
        for m in range(n):
            u[m] = c * xs[m] - s * ys[m]
            v[m] = s * xs[m] + c * ys[m]
        for k in range(k0, starts[g + 1]):
            txk = tx[k]
            tyk = ty[k]
            a0 = np.int64(0)
            a1 = np.int64(0)
            # the occupied cells first: I and Σ J(S) are then final
            a0, a1 = _count_cells(codes, u, v, tcodes, lut, txk, tyk, 0, n_occ, a0, a1)
            i_ = a0 & 0xFFFF
            js = (a0 >> 16) & 0xFFFF
            ub = 2.0 * i_ / (js + i_) if js + i_ > 0 else 0.0
            if js < need_js or ub * 1e6 + n_pred * 1e-3 < beat_key:
                skipped[k] = True
            else:
                a0, a1 = _count_cells(codes, u, v, tcodes, lut, txk, tyk, n_occ, n_known, a0, a1)
                i_ = a0 & 0xFFFF
                den = ((a0 >> 16) & 0xFFFF) + ((a0 >> 32) & 0xFFFF)    # Σ J(S) + Σ J(C̃), now final
                psi = 2.0 * i_ / max(den, 1.0) if den > 0 else 0.0
                if psi * 1e6 + n_pred * 1e-3 < beat_key:
                    skipped[k] = True
                else:
                    a0, a1 = _count_cells(codes, u, v, tcodes, lut, txk, tyk, n_known, n, a0, a1)
            for f in range(4):
                out[k, f] += (a0 >> (16 * f)) & 0xFFFF
                out[k, 4 + f] += (a1 >> (16 * f)) & 0xFFFF


def score_cells(codes, xs, ys, tcodes, theta, tx, ty, out, need_js: int = 0, beat_key: float = -math.inf):
    """Add to ``out`` (int64 ``(K, 8)``) the counts of transforms ``(theta, tx, ty)`` (float64
    ``(K,)``) over target cells ``(xs, ys)`` (float64 cell coordinates, int64 ``tcodes``) on the
    uint8 ``codes`` raster. With ``need_js`` / ``beat_key`` (module docstring; used for windows
    up to :data:`MAX_CELLS` cells), the rows that cannot pass ``Σ J(S) ≥ need_js`` or reach the
    key ``beat_key`` are only partly counted; returns the bool ``(K,)`` mask of those."""
    K = len(theta)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(theta) != 0) + 1, [K]]).astype(np.int64)
    occ = (tcodes & OCC_BIT) != 0
    known = (tcodes & KNOWN_BIT) != 0
    # occupied cells first, then the other known ones, then the predictable unknown ones
    order = np.concatenate([np.flatnonzero(occ), np.flatnonzero(known & ~occ), np.flatnonzero(~known & ~occ)])
    xs, ys, tcodes = xs[order], ys[order], tcodes[order]
    n_occ = int(occ.sum())
    n_known = int(known.sum())
    n_pred = len(xs) - n_known
    if len(xs) > MAX_CELLS:
        need_js, beat_key = 0, -math.inf     # the bound needs all occupied cells in one call
    cs, sn = np.cos(theta), np.sin(theta)
    skipped = np.zeros(K, np.bool_)
    for a in range(0, len(xs), MAX_CELLS):
        b = a + MAX_CELLS
        _kernel(codes, xs[a:b], ys[a:b], tcodes[a:b], n_occ if a == 0 else 0, n_known if a == 0 else 0, starts, cs,
                sn, tx, ty,
                _COUNT_TABLE, int(need_js), float(beat_key), n_pred, out, skipped)
    return skipped
