"""Dice similarity Ψ between a target structure and a transformed reference region.

The structure-similarity measure of P-SLAM's prediction step (Chang et al., IEEE T-RO 2007).

Tri-state rasters throughout: ``1`` occupied, ``0`` free, ``-1`` unknown (int8, ``[row, col]``,
row 0 = lowest y). With ``S_f`` the target window and ``C̃_f'`` the reference region carried onto
the window by a rigid transform Γ,

    I(i, j) = 1  if S_f(i, j) and C̃_f'(i, j) are both occupied, else 0
    J(R, i, j) = 1  if R(i, j) is occupied, else 0
    Ψ = 2 · Σ I(i, j) / (Σ J(S_f, i, j) + Σ J(C̃_f', i, j))

with the sums over the **known cells**: the cells ``M`` known in both ``S_f`` and ``C̃_f'`` (an
unknown cell cannot agree or disagree). Ψ ∈ [0, 1]; Ψ = 0 when neither has an occupied cell in
``M``. A wall of the reference that lands on known free space of the target counts in
``Σ J(C̃)`` but not in ``Σ I``, so contradictions lower Ψ.

Transforms act on **cell coordinates** ``(x, y) = (col, row)`` (see :mod:`pslam.agent.prediction.features`):
a target cell at ``p`` takes the state of the map cell nearest to ``q = R(θ) p + t``, i.e.
``map[floor(q_y + 0.5), floor(q_x + 0.5)]`` (nearest neighbour; cells outside the map are
unknown). :func:`score_transforms` evaluates many transforms at once (numba, one thread:
:mod:`pslam.agent.prediction.score_kernel`) and returns per transform the counts that Ψ and the
predictor's acceptance tests need.
"""
from __future__ import annotations

import math

import numpy as np

from pslam.agent.prediction.score_kernel import KNOWN_BIT, NEAR_BIT, OCC_BIT, score_cells
from pslam.core.tristate import OCCUPIED, check_tristate

#: Columns of the count matrix returned by :func:`score_transforms`.
COUNT_FIELDS = ("I", "JS", "JC", "overlap", "gain", "gain_occ", "near_S", "near_C")
I_, JS_, JC_, OVERLAP_, GAIN_, GAIN_OCC_, NEAR_S_, NEAR_C_ = range(8)


def dice_counts(S, C, known=None) -> tuple[int, int, int, int]:
    """``(Σ I, Σ J(S), Σ J(C), |M|)`` over ``M`` = cells known in both (and in ``known`` if given)."""
    S = check_tristate(S, "S")
    C = check_tristate(C, "C")
    if S.shape != C.shape:
        raise ValueError(f"S and C must have the same shape, got {S.shape} and {C.shape}")
    m = (S >= 0) & (C >= 0)
    if known is not None:
        known = np.asarray(known, bool)
        if known.shape != S.shape:
            raise ValueError(f"known must have shape {S.shape}, got {known.shape}")
        m &= known
    s1 = (S == OCCUPIED) & m
    c1 = (C == OCCUPIED) & m
    return int((s1 & c1).sum()), int(s1.sum()), int(c1.sum()), int(m.sum())


def dice(S, C, known=None) -> float:
    """Ψ(S, C) = 2 Σ I / (Σ J(S) + Σ J(C)) over the cells known in both (0 if no occupied cell)."""
    i, js, jc, _ = dice_counts(S, C, known)
    return 2.0 * i / (js + jc) if js + jc > 0 else 0.0


def psi_from_counts(counts: np.ndarray) -> np.ndarray:
    """Ψ per row of a ``(K, 8)`` count matrix from :func:`score_transforms` (0 where undefined)."""
    c = np.asarray(counts, np.float64)
    den = c[..., JS_] + c[..., JC_]
    return np.where(den > 0, 2.0 * c[..., I_] / np.maximum(den, 1.0), 0.0)


def cell_codes(grid, near=None) -> np.ndarray:
    """uint8 ``(H, W)`` codes of a tri-state raster for :func:`score_transforms`: bit 0
    (:data:`KNOWN_BIT`) known, bit 1 occupied, bit 2 ``near`` (:func:`near_occupied`, computed if None)."""
    grid = np.asarray(grid)
    near = near_occupied(grid) if near is None else np.asarray(near)
    codes = (grid >= 0).view(np.uint8) * np.uint8(KNOWN_BIT)
    codes |= (grid == OCCUPIED).view(np.uint8) * np.uint8(OCC_BIT)
    codes |= (near != 0).view(np.uint8) * np.uint8(NEAR_BIT)
    return codes


def near_occupied(grid, tolerance: int = 1) -> np.ndarray:
    """uint8 raster: 1 where an occupied cell lies within ``tolerance`` cells (Chebyshev)."""
    import cv2
    occ = (np.asarray(grid) == OCCUPIED).astype(np.uint8)
    if tolerance <= 0:
        return occ
    return cv2.dilate(occ, np.ones((2 * tolerance + 1, 2 * tolerance + 1), np.uint8))


def psi_tolerant_from_counts(counts: np.ndarray) -> np.ndarray:
    """Ψ with a one-cell tolerance, used only to *rank* candidate transforms before refinement:
    ``Ψ_1 = (near_S + near_C) / (Σ J(S) + Σ J(C̃))`` over M, where ``near_S`` counts target
    occupied cells with a reference occupied cell within one cell and ``near_C`` the converse
    (so ``Ψ_1 ∈ [0, 1]``, ``Ψ_1 ≥ Ψ``, and a wall one cell off still scores)."""
    c = np.asarray(counts, np.float64)
    den = c[..., JS_] + c[..., JC_]
    return np.where(den > 0, (c[..., NEAR_S_] + c[..., NEAR_C_]) / np.maximum(den, 1.0), 0.0)


def score_transforms(grid, window, theta, tx, ty, predictable=None, near=None, codes=None) -> np.ndarray:
    """Counts for each transform ``q = R(theta_k) p + (tx_k, ty_k)`` of the target window.

    ``grid``: the tri-state map (int8), used both as the target (the window) and as the reference
    (the transformed cells). ``window``: ``(r0, c0, h, w)`` cells (may extend past the map; outside
    is unknown). ``predictable``: bool ``(h, w)``, the unknown target cells a hypothesis may fill
    (default: every unknown cell). ``near``: :func:`near_occupied` of ``grid`` (computed if None).
    Returns int64 ``(K, 8)`` with columns :data:`COUNT_FIELDS`: ``I``, ``JS``, ``JC``, ``overlap``
    (= |M|) over the cells known in both, ``gain`` = predictable target cells whose reference is
    known, ``gain_occ`` = those whose reference is occupied, ``near_S`` / ``near_C`` = target /
    reference occupied cells (in M) with an occupied cell of the other within one cell.
    ``codes``: :func:`cell_codes` of ``grid`` (with ``near``), to share between calls on one map.
    The work is done by :func:`~pslam.agent.prediction.score_kernel.score_cells` (only the target
    cells that can count are visited; transforms with the same θ in a row share the rotation).
    """
    return score_for_search(grid, window, theta, tx, ty, predictable, near, codes)[0]


def score_for_search(grid, window, theta, tx, ty, predictable=None, near=None, codes=None,
                     need_js: int = 0, beat_key: float = -math.inf) -> tuple[np.ndarray, np.ndarray]:
    """:func:`score_transforms` for the registration search: ``(counts, skipped)``, where the rows
    of ``skipped`` are only partly counted because they cannot pass ``Σ J(S) ≥ need_js`` or reach
    the search key ``Ψ·1e6 + gain·1e-3 ≥ beat_key``
    (:mod:`pslam.agent.prediction.score_kernel`); the other rows are exact."""
    grid = np.ascontiguousarray(check_tristate(grid, "grid"), np.int8)
    r0, c0, h, w = (int(v) for v in window)
    if h <= 0 or w <= 0:
        raise ValueError(f"window must have positive size, got {window}")
    if predictable is None:
        predictable = np.ones((h, w), np.bool_)
    predictable = np.ascontiguousarray(predictable, np.bool_)
    if predictable.shape != (h, w):
        raise ValueError(f"predictable must have shape {(h, w)}, got {predictable.shape}")
    theta = np.atleast_1d(np.asarray(theta, np.float64))
    tx = np.ascontiguousarray(np.broadcast_to(np.asarray(tx, np.float64), theta.shape))
    ty = np.ascontiguousarray(np.broadcast_to(np.asarray(ty, np.float64), theta.shape))
    if codes is None:
        if near is not None and np.shape(near) != grid.shape:
            raise ValueError(f"near must have the grid's shape {grid.shape}, got {np.shape(near)}")
        codes = cell_codes(grid, near)
    elif codes.shape != grid.shape or codes.dtype != np.uint8:
        raise ValueError(f"codes must be uint8 with the grid's shape {grid.shape}")
    out = np.zeros((len(theta), 8), np.int64)
    skipped = np.zeros(len(theta), bool)
    if len(theta):
        tc = crop_window(codes, window, 0)
        ii, jj = np.nonzero((tc & KNOWN_BIT).astype(bool) | predictable)   # cells that can count
        # the kernel counts a target cell without the known bit as predictable unknown
        skipped = score_cells(np.ascontiguousarray(codes), (jj + c0).astype(np.float64),
                              (ii + r0).astype(np.float64), tc[ii, jj].astype(np.int64), theta, tx, ty, out,
                              need_js, beat_key)
    return out, skipped


def sample_transformed(grid, window, theta: float, tx: float, ty: float) -> np.ndarray:
    """``C̃``: the reference carried onto the window by ``q = R(theta) p + t`` (int8 ``(h, w)``,
    nearest neighbour, unknown outside the map) — the same sampling as :func:`score_transforms`."""
    grid = check_tristate(grid, "grid")
    r0, c0, h, w = (int(v) for v in window)
    yy, xx = np.mgrid[r0:r0 + h, c0:c0 + w].astype(np.float64)
    c, s = math.cos(theta), math.sin(theta)
    qc = np.floor(c * xx - s * yy + tx + 0.5).astype(np.int64)
    qr = np.floor(s * xx + c * yy + ty + 0.5).astype(np.int64)
    H, W = grid.shape
    ok = (qr >= 0) & (qr < H) & (qc >= 0) & (qc < W)
    out = np.full((h, w), -1, np.int8)
    out[ok] = grid[qr[ok], qc[ok]]
    return out


def known_in_window(grid, window) -> int:
    """How many cells of the window ``(r0, c0, h, w)`` of tri-state ``grid`` are known (outside the
    grid: unknown) — ``(crop_window(grid, window) >= 0).sum()`` without the copy."""
    r0, c0, h, w = (int(v) for v in window)
    H, W = grid.shape
    view = grid[max(r0, 0):min(r0 + h, H), max(c0, 0):min(c0 + w, W)]
    return int(np.count_nonzero(view >= 0))


def crop_window(grid, window, fill: int = -1) -> np.ndarray:
    """The window ``(r0, c0, h, w)`` of ``grid`` as an ``(h, w)`` array, ``fill`` outside the grid."""
    r0, c0, h, w = (int(v) for v in window)
    H, W = grid.shape
    out = np.full((h, w), fill, grid.dtype)
    ra, rb = max(r0, 0), min(r0 + h, H)
    ca, cb = max(c0, 0), min(c0 + w, W)
    if ra < rb and ca < cb:
        out[ra - r0:rb - r0, ca - c0:cb - c0] = grid[ra:rb, ca:cb]
    return out
