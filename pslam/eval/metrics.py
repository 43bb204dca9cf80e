"""Trajectory and map quality metrics.

Definitions (they reproduce the dead-reckoning table of ``shared/datasets/README.md``:
intel-noisy 9.24 m / 0.047 m / 2.28 deg, freiburg-079-noisy 21.98 m / 0.044 m / 3.38 deg):

* **Association** (:func:`associate`): estimate and reference are matched by timestamp (nearest,
  within ``max_dt``). Poses whose timestamp is out of order in their file (a timestamp larger than a
  later one or smaller than an earlier one, as happens 4 times in the intel log) cannot be associated
  unambiguously and are dropped on both sides, *both* members of each inverted pair.
* **Order matching** (:func:`match_poses`): logs whose messages carry one constant time stamp (the
  data sets' ``belgioioso``) or a clock that runs backwards (``infinite-corridor``) cannot be
  associated by time; when either clock is unusable (fewer than half of its consecutive time
  stamps increase: :func:`clock_usable`), estimate pose ``k`` is matched with reference pose ``k``
  (the estimate may be a prefix of the reference, never longer; ``matching: "order"`` in the scores).
* **ATE** (:func:`ate`): RMSE of the position difference over associated pairs, with *no* alignment
  (SLAM and reference start at the same pose, so the frames coincide). **Aligned ATE**
  (:func:`ate_aligned`): the same after the best rigid 2-D alignment of the estimate onto the
  reference (Umeyama 1991 without scale: rotation + translation minimising the squared position
  error), which is what evo's ``evo_ape --align`` reports.
* **RPE** (:func:`rpe`): for every associated reference pose ``i`` the partner ``j`` is the first
  later pose whose cumulative reference path length from ``i`` is ``>= delta`` (1 m). The error is
  ``(ref_i^-1 ref_j)^-1 (est_i^-1 est_j)``; the reported numbers are the *mean* translation norm (m)
  and the *mean* absolute rotation (deg) over all such (overlapping) pairs.
* **Map** (:func:`map_scores`): precision / recall / IoU of occupied cells of an estimated grid against
  a ground-truth raster, after resampling the estimate onto the ground-truth grid; an optional
  tolerance in cells counts a cell as matched if an occupied cell of the other map lies within it.
* **Cell counts** (:func:`fraction`, :func:`precision_counts`, :func:`prf_counts`, :func:`prf_masks`):
  the precision / recall / IoU arithmetic every cell score of :mod:`pslam.eval` uses (NaN for an
  empty denominator): precision ``TP / (TP + FP)``, recall ``TP / (TP + FN)``, IoU
  ``TP / (TP + FP + FN)``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pslam.core.geometry import GridSpec, relative_pose, wrap_angle

# ---------------------------------------------------------------------------------------------
# cell counts

def fraction(num, den) -> float:
    """``num / den``, NaN when ``den`` is 0."""
    return num / den if den else float("nan")


def chance_counts(cells: int, occupied: int) -> dict:
    """``{"cells", "occupied_cells", "occupied", "free"}``: of ``cells`` known cells, ``occupied``
    are walls (shares as fractions)."""
    return {"cells": cells, "occupied_cells": occupied, "occupied": fraction(occupied, cells),
            "free": fraction(cells - occupied, cells)}


def precision_counts(cells: int, correct: int) -> dict:
    """``{"cells", "correct", "precision"}``: of ``cells`` predictions, ``correct`` were right."""
    return {"cells": cells, "correct": correct, "precision": fraction(correct, cells)}


def prf_counts(tp: int, fp: int, fn: int) -> dict:
    """``{"tp", "fp", "fn", "precision", "recall", "iou"}`` from the three counts."""
    return {"tp": tp, "fp": fp, "fn": fn, "precision": fraction(tp, tp + fp), "recall": fraction(tp, tp + fn),
            "iou": fraction(tp, tp + fp + fn)}


def prf_masks(pred: np.ndarray, truth: np.ndarray, domain: np.ndarray) -> dict:
    """:func:`prf_counts` of boolean rasters: predicted cells ``pred`` against true cells ``truth``;
    a missed true cell (FN) counts only inside ``domain`` (where a prediction could have been made)."""
    return prf_counts(int((pred & truth).sum()), int((pred & ~truth).sum()), int((truth & domain & ~pred).sum()))


# ---------------------------------------------------------------------------------------------
# trajectories

def monotone_mask(timestamps) -> np.ndarray:
    """True for timestamps that are >= every earlier one and <= every later one (strictly ordered)."""
    t = np.asarray(timestamps, np.float64)
    if len(t) == 0:
        return np.zeros(0, bool)
    run_max = np.maximum.accumulate(t)
    later_min = np.minimum.accumulate(t[::-1])[::-1]
    return (t >= run_max) & (t <= later_min)


def associate(t_est, t_ref, max_dt: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(i_est, i_ref)`` of pairs matched by nearest timestamp within ``max_dt`` seconds,
    in reference order, each pose used at most once; out-of-order poses are dropped."""
    t_est = np.asarray(t_est, np.float64)
    t_ref = np.asarray(t_ref, np.float64)
    ie = np.nonzero(monotone_mask(t_est))[0]
    ir = np.nonzero(monotone_mask(t_ref))[0]
    if len(ie) == 0 or len(ir) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    te = t_est[ie]
    k = np.clip(np.searchsorted(te, t_ref[ir]), 1, max(len(te) - 1, 1))
    if len(te) == 1:
        best = np.zeros(len(ir), np.int64)
    else:
        left, right = k - 1, k
        best = np.where(np.abs(te[left] - t_ref[ir]) <= np.abs(te[right] - t_ref[ir]), left, right)
    ok = np.abs(te[best] - t_ref[ir]) <= max_dt
    best, ir = best[ok], ir[ok]
    # one-to-one: keep the first reference pose for each estimate pose
    _, first = np.unique(best, return_index=True)
    first.sort()
    return ie[best[first]], ir[first]


def relative_motion(poses: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """``poses[i]^-1 ⊕ poses[j]`` for index arrays, shape ``(K, 3)``."""
    p = np.asarray(poses, np.float64)
    return relative_pose(p[i], p[j])


def align_rigid_2d(est_xy, ref_xy) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)``, the 2x2 rotation and translation (m) minimising ``sum |R e_k + t - r_k|^2`` over
    associated positions (Umeyama, IEEE PAMI 1991, without scale; a reflection is never returned)."""
    e = np.asarray(est_xy, np.float64)[:, :2]
    r = np.asarray(ref_xy, np.float64)[:, :2]
    if len(e) == 0:
        return np.eye(2), np.zeros(2)
    me, mr = e.mean(0), r.mean(0)
    cov = (r - mr).T @ (e - me) / len(e)
    u, _, vt = np.linalg.svd(cov)
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    rot = u @ d @ vt
    return rot, mr - rot @ me


def ate_aligned(est_xy, ref_xy) -> float:
    """ATE (m) after :func:`align_rigid_2d` of the estimate onto the reference."""
    e = np.asarray(est_xy, np.float64)[:, :2]
    rot, t = align_rigid_2d(e, ref_xy)
    return ate(e @ rot.T + t, ref_xy)


def ate(est_xy, ref_xy) -> float:
    """Absolute trajectory error: position RMSE (m) of already associated poses, no alignment."""
    d = np.asarray(est_xy, np.float64)[:, :2] - np.asarray(ref_xy, np.float64)[:, :2]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if len(d) else float("nan")


def rpe_pairs(ref: np.ndarray, delta: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(i, j)``: ``j`` is the first pose with reference path length from ``i`` >= ``delta``."""
    ref = np.asarray(ref, np.float64)
    if len(ref) < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    seg = np.hypot(np.diff(ref[:, 0]), np.diff(ref[:, 1]))
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    j = np.searchsorted(cum, cum + delta, side="left")
    i = np.arange(len(ref))
    ok = j < len(ref)
    return i[ok], j[ok]


def rpe(est: np.ndarray, ref: np.ndarray, delta: float = 1.0) -> tuple[float, float, int]:
    """Relative pose error over pairs ``delta`` metres of reference travel apart (already associated
    ``(N, 3)`` arrays): ``(mean translation error m, mean rotation error deg, number of pairs)``."""
    i, j = rpe_pairs(ref, delta)
    if len(i) == 0:
        return float("nan"), float("nan"), 0
    de = relative_motion(est, i, j)
    dr = relative_motion(ref, i, j)
    # error = dr^-1 ⊕ de
    c, s = np.cos(dr[:, 2]), np.sin(dr[:, 2])
    ex, ey = de[:, 0] - dr[:, 0], de[:, 1] - dr[:, 1]
    et = np.hypot(c * ex + s * ey, -s * ex + c * ey)
    er = np.degrees(np.abs(wrap_angle(de[:, 2] - dr[:, 2])))
    return float(et.mean()), float(er.mean()), int(len(i))


@dataclass
class TrajectoryScores:
    """ATE without and with rigid alignment (m), mean RPE (m, deg), the number of associated pose
    pairs and of RPE pairs, and how poses were matched (``"time"`` or ``"order"``)."""

    ate_m: float
    ate_aligned_m: float
    rpe_trans_m: float
    rpe_rot_deg: float
    pairs: int
    rpe_pairs: int
    matching: str = "time"

    def as_dict(self) -> dict:
        return asdict(self)


def clock_usable(timestamps) -> bool:
    """Whether time stamps can associate poses: at least half of the consecutive differences are
    positive (False for one constant time stamp, or a clock that runs backwards)."""
    d = np.diff(np.asarray(timestamps, np.float64).ravel())
    return len(d) == 0 or np.count_nonzero(d > 0) >= 0.5 * len(d)


def match_poses(t_est, t_ref, max_dt: float = 0.02, matching: str = "auto") -> tuple[np.ndarray, np.ndarray, str]:
    """``(i_est, i_ref, how)``: associated pose indices and ``how`` they were matched.

    ``matching="time"``: :func:`associate`; ``"order"``: estimate pose ``k`` with reference pose ``k``
    (the estimate may be a prefix: a run over the first ``K`` scans); ``"auto"``: by time when both
    clocks are usable (:func:`clock_usable`), otherwise by order. The caller should say so when
    ``how`` is ``"order"``.
    """
    t_est = np.asarray(t_est, np.float64).ravel()
    t_ref = np.asarray(t_ref, np.float64).ravel()
    if matching not in ("auto", "time", "order"):
        raise ValueError(f"matching must be 'auto', 'time' or 'order', got {matching!r}")
    if matching == "time" or (matching == "auto" and clock_usable(t_est) and clock_usable(t_ref)):
        ie, ir = associate(t_est, t_ref, max_dt)
        return ie, ir, "time"
    if len(t_est) > len(t_ref):
        raise ValueError(f"matching by order needs at most as many estimate poses as reference poses, "
                         f"got {len(t_est)} and {len(t_ref)}")
    k = np.arange(len(t_est))
    return k, k.copy(), "order"


def trajectory_scores(t_est, est, t_ref, ref, *, delta: float = 1.0, max_dt: float = 0.02,
                      matching: str = "auto") -> TrajectoryScores:
    """Match poses (:func:`match_poses`), then ATE, aligned ATE and RPE (see the module docstring)."""
    est = np.asarray(est, np.float64).reshape(-1, 3)
    ref = np.asarray(ref, np.float64).reshape(-1, 3)
    ie, ir, how = match_poses(t_est, t_ref, max_dt, matching)
    if len(ie) == 0:
        raise ValueError("no estimate pose could be associated with the reference by timestamp")
    e, r = est[ie], ref[ir]
    tr, rr, n = rpe(e, r, delta)
    return TrajectoryScores(ate(e, r), ate_aligned(e, r), tr, rr, int(len(ie)), n, how)


# ---------------------------------------------------------------------------------------------
# maps

def resample_to(mask: np.ndarray, spec: GridSpec, target: GridSpec) -> np.ndarray:
    """Resample a boolean grid ``mask`` on ``spec`` onto ``target`` (any-of when downsampling:
    a target cell is set if any source cell centre inside it is set)."""
    mask = np.asarray(mask, bool)
    out = np.zeros(target.shape, bool)
    rows, cols = np.nonzero(mask)
    if len(rows):
        xy = spec.cell_to_world(np.stack([rows, cols], 1))
        rc = target.world_to_cell(xy)
        ok = target.contains(rc)
        out[rc[ok, 0], rc[ok, 1]] = True
    if spec.resolution > target.resolution * 1.01:
        # upsample: each target cell takes the source cell its centre lies in
        rr, cc = np.mgrid[0:target.height, 0:target.width]
        xy = target.cell_to_world(np.stack([rr.ravel(), cc.ravel()], 1))
        rc = spec.world_to_cell(xy)
        ok = spec.contains(rc)
        v = np.zeros(len(xy), bool)
        v[ok] = mask[rc[ok, 0], rc[ok, 1]]
        out |= v.reshape(target.shape)
    return out


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    if r <= 0:
        return mask
    import cv2
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.dilate(mask.astype(np.uint8), k).astype(bool)


@dataclass
class MapScores:
    precision: float
    recall: float
    iou: float
    tolerance_cells: int
    occupied_estimate: int
    occupied_truth: int

    def as_dict(self) -> dict:
        return asdict(self)


def map_scores(est_occupied: np.ndarray, est_spec: GridSpec, gt_occupied: np.ndarray,
               gt_spec: GridSpec, tolerance_cells: int = 0, region: np.ndarray | None = None) -> MapScores:
    """Occupied-cell precision / recall / IoU of an estimate against a ground-truth raster.

    The estimate is resampled onto ``gt_spec``. With ``tolerance_cells = r`` an estimated occupied
    cell counts as correct if a true occupied cell lies within ``r`` cells (and vice versa for
    recall); IoU is then ``TP / (TP + FP + FN)`` with those tolerant counts. ``region`` (bool on
    ``gt_spec``) restricts the comparison, e.g. to cells the robot observed.
    """
    est = resample_to(est_occupied, est_spec, gt_spec)
    gt = np.asarray(gt_occupied, bool)
    if region is not None:
        est = est & region
        gt = gt & region
    tp_p = int(np.count_nonzero(est & _dilate(gt, tolerance_cells)))
    tp_r = int(np.count_nonzero(gt & _dilate(est, tolerance_cells)))
    ne, ng = int(est.sum()), int(gt.sum())
    fp, fn = ne - tp_p, ng - tp_r
    tp = 0.5 * (tp_p + tp_r)
    return MapScores(fraction(tp_p, ne), fraction(tp_r, ng), fraction(tp, tp + fp + fn), int(tolerance_cells), ne, ng)
