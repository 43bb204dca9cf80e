"""Registration: find, in the built map, the region most similar to a target structure (step 3).

The seed's optimisation ``C_f' = argmax_{C_f' ∈ M, f' ≠ f} Ψ(C_f', S_f)`` is solved by image
registration instead of exhaustive search: a corner of the target window (control point P1, arm
angles φ1^{P1}, φ2^{P1}) matched to a corner elsewhere in the map with the same opening angle
(control point P2, arms φ1^{P2}, φ2^{P2}) fixes a rigid transform Γ; each candidate is scored with
the Dice similarity Ψ (:mod:`pslam.agent.prediction.similarity`) and the best few are refined by a small local
search. :func:`brute_force_search` is the exactness reference: every integer placement × a set of
rotations, via ``cv2.matchTemplate`` correlations that give Ψ's counts exactly.

Frames
------
Γ maps **target** cell coordinates ``p = (col, row)`` to **reference** cell coordinates
``q = R(θ) p + t`` on the same raster (:class:`RigidTransform`). For a corner pair,

    θ = circmean(φ1^{P2} − φ1^{P1}, φ2^{P2} − φ2^{P1}),      t = P2 − R(θ) P1,

so Γ(P1) = P2 (the seed writes the same matrix with translation ``p^1 − p^2`` for control points
already rotated into one frame). :meth:`RigidTransform.to_world` gives the world-frame (metres)
transform.

Acceptance tests (shared by registration and brute force, :class:`RegistrationConfig`): the cells
known in both (|M|) ≥ ``min_overlap``; occupied cells ``Σ J(S_f)`` and ``Σ J(C̃)`` ≥ ``min_occupied``
each; cells the hypothesis would predict (``gain``) ≥ ``min_gain``; and the window centre ``c``
moves by ``|Γ(c) − c| ≥ min_shift`` cells (f' ≠ f: the reference is another place); and at least
``min_structure_frac`` of the target's occupied cells fall in M (the reference explains most of
the target's walls, not a corner of it next to unknown space).
"""
from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from pslam.agent.prediction.features import Corners
from pslam.agent.prediction.similarity import (
    GAIN_,
    JC_,
    JS_,
    OVERLAP_,
    cell_codes,
    crop_window,
    psi_from_counts,
    psi_tolerant_from_counts,
    score_for_search,
)
from pslam.core.geometry import GridSpec


@dataclass(frozen=True)
class RigidTransform:
    """Γ: ``q = R(theta) p + (tx, ty)`` on cell coordinates ``(col, row)`` of one raster."""

    theta: float
    tx: float
    ty: float

    @property
    def matrix(self) -> np.ndarray:
        """The homogeneous 3×3 matrix Γ (cell coordinates)."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, -s, self.tx], [s, c, self.ty], [0.0, 0.0, 1.0]])

    def apply(self, xy) -> np.ndarray:
        """Γ applied to ``(n, 2)`` cell-coordinate points."""
        xy = np.asarray(xy, float)
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.stack([c * xy[..., 0] - s * xy[..., 1] + self.tx,
                         s * xy[..., 0] + c * xy[..., 1] + self.ty], -1)

    def inverse(self) -> RigidTransform:
        c, s = math.cos(self.theta), math.sin(self.theta)
        return RigidTransform(-self.theta, -(c * self.tx + s * self.ty), -(-s * self.tx + c * self.ty))

    def to_world(self, spec: GridSpec) -> tuple[float, float, float]:
        """``(theta, Tx, Ty)`` with ``Q = R(theta) P + T`` on world metres: with cell centres at
        ``P = o + (p + ½)·res``, ``T = o + res·(t + ½·1) − R(o + ½·res·1)``."""
        o = np.array([spec.origin_x, spec.origin_y])
        r = spec.resolution
        c, s = math.cos(self.theta), math.sin(self.theta)
        R = np.array([[c, -s], [s, c]])
        T = o + r * (np.array([self.tx, self.ty]) + 0.5) - R @ (o + 0.5 * r)
        return (float(self.theta), float(T[0]), float(T[1]))

    def as_dict(self) -> dict:
        return {"theta_rad": self.theta, "tx_cells": self.tx, "ty_cells": self.ty}


@dataclass(frozen=True)
class RegistrationConfig:
    """Registration parameters (cells and degrees).

    ``max_opening_diff_deg``: corners match when their opening angles differ by at most this.
    ``min_overlap`` / ``min_occupied`` / ``min_gain`` / ``min_shift`` / ``min_structure_frac``:
    acceptance tests (module docstring). ``refine_top``: how many of the best distinct candidates
    are refined; each by all shifts of ``±refine_shift`` cells × rotations of ``±refine_deg`` in
    ``refine_step_deg`` steps about the window centre. ``max_candidates``: cap on corner pairs scored (the pairs of the
    target corners nearest the window centre are kept first). ``snap_deg``: a corner pair's Γ whose
    rotation is within this of a multiple of 90° takes that multiple, about the pair's control
    points (0 = off): rooms of one building differ by right angles, while a pair's rotation carries
    the error of its arms' angles, and a copy turned by 90.1° jogs its long walls by a cell where
    nearest-neighbour sampling rounds the other way; the refinement still tries ±``refine_deg``
    (generated offices 100-139, with the predictor's wall alignment: predicted-occupied precision
    89.5 → 90.0 %; docs/learned_predictor.md, session 20).
    """

    max_opening_diff_deg: float = 8.0
    min_overlap: int = 80
    min_occupied: int = 12
    min_gain: int = 40
    min_shift: float = 20.0
    min_structure_frac: float = 0.6
    refine_top: int = 6
    refine_shift: int = 1
    refine_deg: float = 1.0
    refine_step_deg: float = 0.5
    max_candidates: int = 60000
    snap_deg: float = 2.0

    def __post_init__(self):
        if not self.max_opening_diff_deg > 0:
            raise ValueError(f"max_opening_diff_deg must be > 0, got {self.max_opening_diff_deg!r}")
        for name in ("min_overlap", "min_occupied", "min_gain", "refine_top", "refine_shift", "max_candidates"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"RegistrationConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if not (self.min_shift >= 0 and self.refine_deg >= 0 and self.refine_step_deg > 0 and self.snap_deg >= 0):
            raise ValueError("min_shift, refine_deg and snap_deg must be >= 0 and refine_step_deg > 0")


@dataclass
class RegistrationResult:
    """Best transform found (None if no candidate passed the acceptance tests).

    ``psi``: its Ψ; ``counts``: its :data:`~pslam.agent.prediction.similarity.COUNT_FIELDS` counts;
    ``n_candidates``: transforms scored; ``n_valid``: those passing the tests; ``seconds``: wall time.
    """

    transform: RigidTransform | None
    psi: float
    counts: np.ndarray = field(default_factory=lambda: np.zeros(8, np.int64))
    n_candidates: int = 0
    n_valid: int = 0
    seconds: float = 0.0


def window_centre(window) -> np.ndarray:
    """Centre ``(x, y)`` (cell coordinates) of the window ``(r0, c0, h, w)``."""
    r0, c0, h, w = window
    return np.array([c0 + (w - 1) / 2.0, r0 + (h - 1) / 2.0])


def candidate_transforms(target: Corners, reference: Corners, max_opening_diff_deg: float = 8.0):
    """All Γ from corner pairs with similar opening angles (formula in the module docstring).

    Returns ``(theta, tx, ty, i_target, i_reference)`` arrays.
    """
    if len(target) == 0 or len(reference) == 0:
        z = np.zeros(0)
        return z, z, z, np.zeros(0, np.int64), np.zeros(0, np.int64)
    d_op = np.abs(target.opening[:, None] - reference.opening[None, :])
    it, ir = np.nonzero(d_op <= math.radians(max_opening_diff_deg))
    d1 = reference.phi[ir, 0] - target.phi[it, 0]
    d2 = reference.phi[ir, 1] - target.phi[it, 1]
    theta = np.arctan2(np.sin(d1) + np.sin(d2), np.cos(d1) + np.cos(d2))
    c, s = np.cos(theta), np.sin(theta)
    p = target.xy[it]
    q = reference.xy[ir]
    tx = q[:, 0] - (c * p[:, 0] - s * p[:, 1])
    ty = q[:, 1] - (s * p[:, 0] + c * p[:, 1])
    return theta, tx, ty, it, ir


def _centre_shift(theta, tx, ty, centre) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    qx = c * centre[0] - s * centre[1] + tx
    qy = s * centre[0] + c * centre[1] + ty
    return np.hypot(qx - centre[0], qy - centre[1])


def acceptance_mask(counts: np.ndarray, shift: np.ndarray, config: RegistrationConfig,
                    target_occupied: int = 0) -> np.ndarray:
    """Boolean per transform: passes the acceptance tests of the module docstring
    (``target_occupied``: occupied cells of the whole target window)."""
    need_js = _need_js(config, target_occupied)
    return ((counts[:, OVERLAP_] >= config.min_overlap) & (counts[:, JS_] >= need_js)
            & (counts[:, JC_] >= config.min_occupied) & (counts[:, GAIN_] >= config.min_gain)
            & (shift >= config.min_shift))


def _need_js(config: RegistrationConfig, target_occupied: int) -> int:
    """Smallest ``Σ J(S)`` passing the acceptance tests."""
    return max(config.min_occupied, int(math.ceil(config.min_structure_frac * target_occupied)))


def _search_key(psi, valid, counts):
    """The order of :func:`_best`: Ψ, then gain, as one float per transform."""
    return np.where(valid, psi, -1.0) * 1e6 + np.where(valid, counts[:, GAIN_], 0) * 1e-3


def _best(psi, valid, counts):
    """Index of the best valid transform: highest Ψ, then highest gain."""
    if not valid.any():
        return -1
    return int(np.argmax(_search_key(psi, valid, counts)))


@functools.lru_cache(maxsize=8)
def _refine_offsets(refine_deg: float, step_deg: float, shift: int):
    """The refinement's rotations (rad) and centre shifts (cells) about a seed, flattened in
    ``meshgrid(dθ, ds, ds, indexing="ij")`` order (read-only)."""
    dth = np.radians(np.arange(-refine_deg, refine_deg + 1e-9, step_deg))
    ds = np.arange(-shift, shift + 1, dtype=float)
    out = tuple(a.ravel() for a in np.meshgrid(dth, ds, ds, indexing="ij"))
    for a in out:
        a.flags.writeable = False
    return out


def register(grid, window, target: Corners, reference: Corners, predictable=None,
             config: RegistrationConfig | None = None, near=None, codes=None) -> RegistrationResult:
    """Registration search for the target window ``(r0, c0, h, w)`` of tri-state ``grid``.

    ``target``: corners inside the window (cell coordinates of ``grid``); ``reference``: corners of
    the whole built map. Every compatible pair gives a Γ (:func:`candidate_transforms`); Γs are
    deduplicated (0.25° × 0.5 cell bins of θ and Γ(c)), scored with Ψ over the window
    (:func:`~pslam.agent.prediction.similarity.score_transforms`); the ``refine_top`` distinct ones with the
    best one-cell-tolerant Ψ (:func:`~pslam.agent.prediction.similarity.psi_tolerant_from_counts`, robust to
    the one-cell error of a corner estimate) are refined about the window centre; the result is the
    transform of highest exact Ψ passing the acceptance tests. ``near``: precomputed
    :func:`~pslam.agent.prediction.similarity.near_occupied` of ``grid``, or ``codes``: its
    :func:`~pslam.agent.prediction.similarity.cell_codes` (shared by the calls on one map).
    """
    config = config or RegistrationConfig()
    t0 = time.perf_counter()
    centre = window_centre(window)
    theta, tx, ty, it, ir = candidate_transforms(target, reference, config.max_opening_diff_deg)
    if config.snap_deg > 0 and len(theta):
        # a rotation within snap_deg of a right angle is that right angle, about the corner pair
        right = np.round(theta / (np.pi / 2)) * (np.pi / 2)
        square = np.abs(theta - right) <= np.radians(config.snap_deg)
        theta = np.where(square, right, theta)
        c, s = np.cos(theta), np.sin(theta)
        p, q = target.xy[it], reference.xy[ir]
        tx = np.where(square, q[:, 0] - (c * p[:, 0] - s * p[:, 1]), tx)
        ty = np.where(square, q[:, 1] - (s * p[:, 0] + c * p[:, 1]), ty)
    if len(theta) > config.max_candidates:
        dist = np.hypot(*(target.xy[it] - centre).T)
        keep = np.argsort(dist, kind="stable")[:config.max_candidates]
        theta, tx, ty = theta[keep], tx[keep], ty[keep]
    if len(theta) == 0:
        return RegistrationResult(None, 0.0, seconds=time.perf_counter() - t0)
    # deduplicate on (theta, image of the centre)
    c, s = np.cos(theta), np.sin(theta)
    qx = c * centre[0] - s * centre[1] + tx
    qy = s * centre[0] + c * centre[1] + ty
    k0 = np.round(np.degrees(np.mod(theta, 2 * np.pi)) / 0.25).astype(np.int64) % 1440
    k1, k2 = np.round(qx / 0.5).astype(np.int64), np.round(qy / 0.5).astype(np.int64)
    # first occurrence of each distinct key in lexicographic order, as np.unique(axis=0, return_index=True)
    order = np.lexsort((k2, k1, k0))
    k0, k1, k2 = k0[order], k1[order], k2[order]
    new = np.ones(len(order), bool)
    new[1:] = (k0[1:] != k0[:-1]) | (k1[1:] != k1[:-1]) | (k2[1:] != k2[:-1])
    first = order[new]
    theta, tx, ty = theta[first], tx[first], ty[first]
    codes = cell_codes(grid, near) if codes is None else codes
    n_occ = int((crop_window(np.asarray(grid), window) == 1).sum())
    need_js = _need_js(config, n_occ)   # rows below it are left partly counted: they are invalid anyway
    counts, skip = score_for_search(grid, window, theta, tx, ty, predictable, codes=codes, need_js=need_js)
    psi = psi_from_counts(counts)
    rank = psi_tolerant_from_counts(counts)
    shift = _centre_shift(theta, tx, ty, centre)
    valid = acceptance_mask(counts, shift, config, n_occ) & ~skip
    n_cand, n_valid = len(theta), int(valid.sum())
    if config.refine_top > 0 and valid.any():
        # rank by the one-cell-tolerant Ψ (a candidate one cell off its best placement still ranks
        # high), refine the best distinct ones by exact Ψ
        order = np.argsort(-np.where(valid, rank, -1.0), kind="stable")
        seeds = [k for k in order[:config.refine_top * 8].tolist() if valid[k]]
        # keep distinct seeds (centre pose differs by > 2 cells or > 2 deg); Python floats: numpy's IEEE ops
        chosen = []
        cx, cy = float(centre[0]), float(centre[1])
        for k in seeds:
            th, c, s = float(theta[k]), math.cos(theta[k]), math.sin(theta[k])
            qk = (c * cx - s * cy + float(tx[k]), s * cx + c * cy + float(ty[k]))
            dup = False
            for th2, q2 in chosen:
                if (abs(math.remainder(th - th2, 2 * math.pi)) < math.radians(2)
                        and np.hypot(qk[0] - q2[0], qk[1] - q2[1]) < 2):
                    dup = True
                    break
            if not dup:
                chosen.append((th, qk))
            if len(chosen) >= config.refine_top:
                break
        DT, DX, DY = _refine_offsets(config.refine_deg, config.refine_step_deg, config.refine_shift)
        th_r, tx_r, ty_r = [], [], []
        for th0, q0 in chosen:
            th1 = th0 + DT
            qx1 = q0[0] + DX
            qy1 = q0[1] + DY
            c1, s1 = np.cos(th1), np.sin(th1)
            th_r.append(th1)
            tx_r.append(qx1 - (c1 * centre[0] - s1 * centre[1]))
            ty_r.append(qy1 - (s1 * centre[0] + c1 * centre[1]))
        th_r, tx_r, ty_r = np.concatenate(th_r), np.concatenate(tx_r), np.concatenate(ty_r)
        # refined transforms that cannot beat the best so far are not counted to the end
        beat = float(_search_key(psi, valid, counts)[valid].max())
        counts_r, skip_r = score_for_search(grid, window, th_r, tx_r, ty_r, predictable, codes=codes,
                                            need_js=need_js, beat_key=beat)
        psi_r = psi_from_counts(counts_r)
        valid_r = acceptance_mask(counts_r, _centre_shift(th_r, tx_r, ty_r, centre), config, n_occ) & ~skip_r
        theta = np.concatenate([theta, th_r])
        tx = np.concatenate([tx, tx_r])
        ty = np.concatenate([ty, ty_r])
        counts = np.concatenate([counts, counts_r])
        psi = np.concatenate([psi, psi_r])
        valid = np.concatenate([valid, valid_r])
        n_cand += len(th_r)
    k = _best(psi, valid, counts)
    dt = time.perf_counter() - t0
    if k < 0:
        return RegistrationResult(None, 0.0, n_candidates=n_cand, n_valid=n_valid, seconds=dt)
    return RegistrationResult(RigidTransform(float(theta[k]), float(tx[k]), float(ty[k])), float(psi[k]),
                              counts[k].copy(), n_cand, n_valid, dt)


def _scatter_template(values: np.ndarray, oy: np.ndarray, ox: np.ndarray, shape) -> np.ndarray:
    t = np.zeros(shape[0] * shape[1], np.float64)
    np.add.at(t, oy * shape[1] + ox, values)
    return t.reshape(shape).astype(np.float32)


def _ccorr(img: np.ndarray, tpl: np.ndarray) -> np.ndarray:
    """``cv2.matchTemplate(TM_CCORR)`` of an indicator image with a template, rounded to counts."""
    return np.rint(cv2.matchTemplate(img, tpl, cv2.TM_CCORR)).astype(np.float64)


def brute_force_search(grid, window, predictable=None, rotations_deg=None,
                       config: RegistrationConfig | None = None, subcell: int = 1) -> RegistrationResult:
    """Exhaustive search: every integer placement T of the window centre × every rotation.

    For rotation θ the window cell ``u`` lands on ``round(R(θ)(u − c)) + T`` (``c`` the integer
    cell at the window's centre), the same nearest-neighbour rule as registration. Scattering the
    target's indicator images (occupied, known, predictable) onto those offsets gives templates
    ``F``; ``cv2.matchTemplate(TM_CCORR)`` of each ``F`` with the map's indicator images (occupied,
    known) yields, for all T at once, ``Σ I``, ``Σ J(S)``, ``Σ J(C̃)``, |M| and the gain, hence Ψ
    exactly (counts are rounded to integers after the float32 correlation). ``rotations_deg``:
    default 0, 1, …, 359. ``subcell`` = k > 1 also tries the k² sub-cell phases δ ∈ {0, 1/k, …}²
    of the translation (cell u lands on ``round(R(u − c) + δ) + T``), so the search grid is
    1/k cell × the rotation step.
    """
    config = config or RegistrationConfig()
    t0 = time.perf_counter()
    grid = np.asarray(grid)
    r0, c0, h, w = (int(v) for v in window)
    if rotations_deg is None:
        rotations_deg = np.arange(0.0, 360.0, 1.0)
    rotations = np.radians(np.asarray(rotations_deg, float))
    S = crop_window(grid, window)
    if predictable is None:
        predictable = S < 0
    pred = np.asarray(predictable, bool) & (S < 0)
    cy, cx = r0 + h // 2, c0 + w // 2
    ii, jj = np.mgrid[0:h, 0:w]
    ux = (c0 + jj - cx).ravel().astype(float)
    uy = (r0 + ii - cy).ravel().astype(float)
    s_occ = (S == 1).ravel().astype(float)
    s_known = (S >= 0).ravel().astype(float)
    s_pred = pred.ravel().astype(float)
    ext = int(math.ceil(math.hypot(h, w) / 2)) + 2
    pad = 2 * ext + 1
    g_occ = cv2.copyMakeBorder((grid == 1).astype(np.float32), pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    g_known = cv2.copyMakeBorder((grid >= 0).astype(np.float32), pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    need_js = max(config.min_occupied, int(math.ceil(config.min_structure_frac * s_occ.sum())))
    best = (-1.0, None, None)
    n_cand = n_valid = 0
    if int(subcell) < 1:
        raise ValueError(f"subcell must be >= 1, got {subcell!r}")
    phases = [(dx / subcell, dy / subcell) for dy in range(int(subcell)) for dx in range(int(subcell))]
    for th, (dx, dy) in ((th, ph) for th in rotations for ph in phases):
        # loop over rotations x phases (tens to hundreds); each is whole-map correlations
        c, s = math.cos(th), math.sin(th)
        ox = np.floor(c * ux - s * uy + dx + 0.5).astype(np.int64)
        oy = np.floor(s * ux + c * uy + dy + 0.5).astype(np.int64)
        omx, omy = ox.min(), oy.min()
        shape = (int(oy.max() - omy + 1), int(ox.max() - omx + 1))
        ox -= omx
        oy -= omy
        F_occ = _scatter_template(s_occ, oy, ox, shape)
        F_known = _scatter_template(s_known, oy, ox, shape)
        F_pred = _scatter_template(s_pred, oy, ox, shape)
        II = _ccorr(g_occ, F_occ)          # Σ I for every placement
        JS = _ccorr(g_known, F_occ)
        JC = _ccorr(g_occ, F_known)
        MM = _ccorr(g_known, F_known)
        G = _ccorr(g_known, F_pred)
        # result[yy, xx] <-> T = (xx - pad - omx, yy - pad - omy)
        Ty = np.arange(II.shape[0]) - pad - omy
        Tx = np.arange(II.shape[1]) - pad - omx
        shift = np.hypot(Tx[None, :] + dx - cx, Ty[:, None] + dy - cy)
        valid = ((MM >= config.min_overlap) & (JS >= need_js) & (JC >= config.min_occupied)
                 & (G >= config.min_gain) & (shift >= config.min_shift))
        n_cand += II.size
        n_valid += int(valid.sum())
        if not valid.any():
            continue
        den = JS + JC
        psi = np.where(valid & (den > 0), 2.0 * II / np.maximum(den, 1.0), -1.0)
        key = psi * 1e6 + np.where(valid, G, 0) * 1e-3
        k = int(np.argmax(key))
        if psi.flat[k] > best[0] or (psi.flat[k] == best[0] and best[1] is not None and key.flat[k] > best[2]):
            yy, xx = divmod(k, II.shape[1])
            T = (float(Tx[xx]) + dx, float(Ty[yy]) + dy)
            counts = np.array([II.flat[k], JS.flat[k], JC.flat[k], MM.flat[k], G.flat[k], 0, 0, 0], np.int64)
            best = (float(psi.flat[k]), (float(th), T, counts), float(key.flat[k]))
    dt = time.perf_counter() - t0
    if best[1] is None:
        return RegistrationResult(None, 0.0, n_candidates=n_cand, n_valid=0, seconds=dt)
    th, (Tx, Ty), counts = best[1]
    c, s = math.cos(th), math.sin(th)
    tf = RigidTransform(th, Tx - (c * cx - s * cy), Ty - (s * cx + c * cy))
    return RegistrationResult(tf, best[0], counts, n_cand, n_valid, dt)
