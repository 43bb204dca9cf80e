"""Learning curves of a training run: episode returns from the workers' SB3 Monitor files, drawn
as a PNG (OpenCV only, no plotting library)."""
from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np

from pslam.io.json_out import to_json


def read_monitor(folder) -> np.ndarray:
    """``(E, 3)`` float array ``(wall time s, episode length, episode return)`` of every episode in
    ``folder/*.monitor.csv``, ordered by wall time (time since each file's start)."""
    rows = []
    for path in sorted(Path(folder).glob("*.monitor.csv")):
        with open(path, newline="") as f:
            lines = [ln for ln in f if not ln.startswith("#")]
        for r in csv.DictReader(lines):
            try:
                rows.append((float(r["t"]), float(r["l"]), float(r["r"])))
            except (KeyError, TypeError, ValueError):
                continue                        # a line cut short by an interrupt
    a = np.array(rows, float).reshape(-1, 3)
    return a[np.argsort(a[:, 0], kind="stable")]


def learning_curve(episodes: np.ndarray, window: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """``(cumulative env steps, running mean return over the last window episodes)``."""
    if len(episodes) == 0:
        return np.zeros(0), np.zeros(0)
    steps = np.cumsum(episodes[:, 1])
    r = episodes[:, 2]
    c = np.cumsum(np.concatenate([[0.0], r]))
    k = np.arange(1, len(r) + 1)
    lo = np.maximum(0, k - window)
    return steps, (c[k] - c[lo]) / (k - lo)


def plot_curve(x: np.ndarray, y: np.ndarray, title: str, xlabel: str, ylabel: str,
               size: tuple[int, int] = (720, 420)) -> np.ndarray:
    """A BGR line plot of ``y`` against ``x`` with labelled axes."""
    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    left, right, top, bottom = 70, 20, 40, 50
    cv2.putText(img, title, (left, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.rectangle(img, (left, top), (w - right, h - bottom), (0, 0, 0), 1)
    cv2.putText(img, xlabel, (w // 2 - 60, h - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, ylabel, (5, top - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    if len(x) < 2:
        cv2.putText(img, "not enough episodes yet", (left + 20, h // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                    (0, 0, 200), 1, cv2.LINE_AA)
        return img
    x0, x1 = float(x.min()), float(x.max())
    y0, y1 = float(y.min()), float(y.max())
    if y1 - y0 < 1e-9:
        y0, y1 = y0 - 1.0, y1 + 1.0
    px = left + (x - x0) / max(x1 - x0, 1e-9) * (w - left - right)
    py = (h - bottom) - (y - y0) / (y1 - y0) * (h - top - bottom)
    pts = np.stack([px, py], 1).round().astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [pts], False, (200, 90, 40), 2, cv2.LINE_AA)
    for v, yy in ((y1, top + 4), (y0, h - bottom)):
        cv2.putText(img, f"{v:.1f}", (5, yy), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for v, xx in ((x0, left), (x1, w - right - 60)):
        cv2.putText(img, f"{v:,.0f}", (xx, h - bottom + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1,
                    cv2.LINE_AA)
    return img


def write_learning_curve(run_dir, out_png=None, window: int = 20) -> Path:
    """Draw the learning curve of the training run in ``run_dir`` (``monitor/``) into ``out_png``
    (default ``run_dir/learning_curve.png``); also writes the points as ``learning_curve.json``."""
    from pslam.io.atomic import write_image_atomic, write_text_atomic

    run_dir = Path(run_dir)
    eps = read_monitor(run_dir / "monitor")
    x, y = learning_curve(eps, window)
    img = plot_curve(x, y, f"{run_dir.name}: mean episode return (last {window} episodes)",
                     "environment steps (policy decisions)", "return")
    out_png = Path(out_png or run_dir / "learning_curve.png")
    write_image_atomic(out_png, img)
    write_text_atomic(out_png.with_suffix(".json"),
                      to_json({"steps": x.tolist(), "mean_return": y.tolist(), "window": window}))
    return out_png
