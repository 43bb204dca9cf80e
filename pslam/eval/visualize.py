"""Pictures of maps: observed cells, predictions in their own colours, trajectories (RGB uint8,
north up; :func:`map_image`, :func:`legend`), and the prediction evaluation's overlay of a
:class:`~pslam.eval.hitrate.EvalResult` (:func:`render_overlay`, BGR for ``cv2.imwrite``)."""
from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from pslam.core.geometry import GridSpec

if TYPE_CHECKING:
    from pslam.eval.hitrate import EvalResult

UNKNOWN = (190, 190, 190)
FREE = (255, 255, 255)
OCCUPIED = (0, 0, 0)
PRED_FREE = (200, 240, 200)
PRED_OCC = (220, 30, 30)
TRUTH_WALL = (150, 150, 230)


def map_image(observed: np.ndarray, predicted: np.ndarray | None, spec: GridSpec, scale: float = 1.0,
              trajectories: dict | None = None, truth_walls: np.ndarray | None = None) -> np.ndarray:
    """RGB picture of a tri-state map (int8 1/0/-1, GridSpec order) with predictions.

    ``predicted``: int8 predicted state of cells (1/0, -1 none), drawn only where ``observed`` is
    unknown: predicted occupied red, predicted free pale green. ``truth_walls``: optional bool
    raster of true walls drawn faintly under unknown cells (for figures). ``trajectories``:
    ``{name: ((K, 2) world points, (r, g, b))}``. ``scale``: output pixels per cell.
    """
    observed = np.asarray(observed)
    img = np.empty(observed.shape + (3,), np.uint8)
    img[:] = UNKNOWN
    unk = observed < 0
    if truth_walls is not None:
        img[unk & truth_walls] = TRUTH_WALL
    img[observed == 0] = FREE
    img[observed == 1] = OCCUPIED
    if predicted is not None:
        img[unk & (predicted == 0)] = PRED_FREE
        img[unk & (predicted == 1)] = PRED_OCC
    img = np.flipud(img)
    if scale != 1.0:
        img = cv2.resize(img, (max(1, int(round(img.shape[1] * scale))), max(1, int(round(img.shape[0] * scale)))),
                         interpolation=cv2.INTER_NEAREST)
    img = np.ascontiguousarray(img)
    for pts, color in (trajectories or {}).values():
        pts = np.asarray(pts, float).reshape(-1, 2)
        if len(pts) < 2:
            continue
        px = spec.world_to_pixel(pts)
        u = (px[:, 0] + 0.5) * scale
        v = (spec.height - (px[:, 1] + 0.5)) * scale
        cv2.polylines(img, [np.round(np.stack([u, v], -1) * 16).astype(np.int32)], False,
                      tuple(int(c) for c in color), max(1, int(round(scale * 0.6))), cv2.LINE_AA, 4)
    return img


def legend(img: np.ndarray, entries: list[tuple[str, tuple[int, int, int]]]) -> np.ndarray:
    """A strip with colour swatches and labels appended below ``img``."""
    h = 26
    strip = np.full((h, img.shape[1], 3), 255, np.uint8)
    x = 6
    for label, color in entries:
        cv2.rectangle(strip, (x, 7), (x + 14, 21), tuple(int(c) for c in color), -1)
        cv2.rectangle(strip, (x, 7), (x + 14, 21), (80, 80, 80), 1)
        cv2.putText(strip, label, (x + 19, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (20, 20, 20), 1, cv2.LINE_AA)
        x += 25 + 8 * len(label)
    return np.vstack([img, strip])


def render_overlay(result: EvalResult, scale: int = 3) -> np.ndarray:
    """BGR image (north up): left, the final map (free white, occupied black, unknown grey) with
    the predictions standing at the end in their own colour (free: light blue, occupied: blue);
    right, every scored prediction coloured by correctness against ground truth (green correct,
    red wrong; light = free, dark = occupied)."""
    tri = result.final_tri
    P = np.where(result.first_pred >= 0, result.first_pred, np.where(tri < 0, result.final_pred, -1))
    base = np.full(tri.shape + (3,), 160, np.uint8)
    base[tri == 0] = (255, 255, 255)
    base[tri == 1] = (0, 0, 0)
    left = base.copy()
    live = (tri < 0) & (result.final_pred >= 0)
    left[live & (result.final_pred == 0)] = (250, 215, 160)
    left[live & (result.final_pred == 1)] = (200, 60, 0)
    right = base.copy()
    right[tri == 0] = (235, 235, 235)
    gt = result.gt_occ if result.gt_occ is not None else (tri == 1)
    ok = (P == 1) & gt | (P == 0) & ~gt
    right[(P == 0) & ok] = (170, 230, 170)
    right[(P == 0) & ~ok] = (150, 150, 255)
    right[(P == 1) & ok] = (0, 140, 0)
    right[(P == 1) & ~ok] = (0, 0, 220)
    img = np.concatenate([np.flipud(left), np.full((tri.shape[0], 4, 3), 255, np.uint8), np.flipud(right)], 1)
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    # trajectory on the left panel
    spec = result.spec
    px = spec.world_to_pixel(result.run.poses[:, :2])
    pts = np.stack([px[:, 0], tri.shape[0] - 1 - px[:, 1]], -1) * scale + scale / 2
    cv2.polylines(img, [np.round(pts).astype(np.int32)], False, (0, 170, 255), 1, cv2.LINE_AA)
    return img
