"""The end of a sweep: ``table.md`` (one row per cell, then the plot's metric by the plot's axis)
and ``plot.png`` (that metric's mean ± std over the other axes against the swept parameter),
both made from the results file's latest record of each cell of the grid.

The figure is drawn with OpenCV, already a dependency of pslam (matplotlib is not one).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pslam.experiments.spec import Cell, SweepSpec
from pslam.io.atomic import write_image_atomic, write_text_atomic


def metric(result: dict | None, path: str):
    """The value at dotted ``path`` of a result (None where absent or not a finite number)."""
    node = result
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, (int, float)) or not math.isfinite(node):
        return None
    return node


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    return str(v) if isinstance(v, int) else f"{v:.4g}"


def by_axis(spec: SweepSpec, grid: list[Cell], latest: dict[str, dict]) -> list[tuple]:
    """``(x value, n, mean, std, missing)`` of the plot metric per value of the plot axis."""
    x, y = spec.plot
    rows = []
    for value in spec.axes.get(x, []):
        vals, missing = [], 0
        for c in grid:
            if c.point.get(x) != value:
                continue
            rec = latest.get(c.key)
            v = metric(rec.get("result") if rec and rec["status"] == "ok" else None, y)
            if v is None:
                missing += 1
            else:
                vals.append(v)
        rows.append((value, len(vals), float(np.mean(vals)) if vals else None,
                     float(np.std(vals)) if vals else None, missing))
    return rows


def sweep_table(spec: SweepSpec, grid: list[Cell], latest: dict[str, dict]) -> str:
    """Markdown: a summary line, one row per cell (axes, status, headline metrics, seconds), and
    the plot metric by the plot axis."""
    axes, heads = list(spec.axes), list(spec.task.headline)
    recs = [latest.get(c.key) for c in grid]
    ok = sum(1 for r in recs if r and r["status"] == "ok")
    err = sum(1 for r in recs if r and r["status"] == "error")
    lines = [f"sweep `{spec.task.name}`: {len(grid)} cells, {ok} ok, {err} failed, {len(grid) - ok - err} not run",
             "", "| key | " + " | ".join(axes + ["status"] + heads + ["seconds"]) + " |",
             "|" + "---|" * (len(axes) + len(heads) + 3)]
    for c, r in zip(grid, recs):
        status = "not run" if r is None else r["status"] if r["status"] == "ok" else f"error: {r['error'][:60]}"
        result = r.get("result") if r and r["status"] == "ok" else None
        cells = [str(c.point[a]) for a in axes] + [status] + [_fmt(metric(result, h)) for h in heads]
        lines.append(f"| {c.key} | " + " | ".join(cells) + f" | {_fmt(r['seconds']) if r else ''} |")
    x, y = spec.plot
    if x is not None:
        lines += ["", f"`{y}` by `{x}` (mean ± std over the other axes)", "", f"| {x} | n | {y} |", "|---|---|---|"]
        for value, n, mean, std, missing in by_axis(spec, grid, latest):
            txt = "n/a" if mean is None else f"{mean:.4g} ± {std:.2g}"
            lines.append(f"| {value} | {n} | {txt}{f' ({missing} missing)' if missing else ''} |")
    return "\n".join(lines) + "\n"


def sweep_plot(spec: SweepSpec, grid: list[Cell], latest: dict[str, dict], size=(640, 420)) -> np.ndarray | None:
    """BGR image: the plot metric's mean ± std against the plot axis (numeric axes to scale,
    others evenly spaced); None when there is nothing to draw."""
    import cv2

    x, y = spec.plot
    if x is None:
        return None
    rows = [r for r in by_axis(spec, grid, latest) if r[2] is not None]
    if not rows:
        return None
    w, h = size
    left, right, top, bottom = 70, 20, 40, 60
    img = np.full((h, w, 3), 255, np.uint8)
    numeric = all(isinstance(r[0], (int, float)) and not isinstance(r[0], bool) for r in rows)
    xs = np.array([float(r[0]) for r in rows]) if numeric else np.arange(len(rows), dtype=float)
    lo = np.array([r[2] - r[3] for r in rows])
    hi = np.array([r[2] + r[3] for r in rows])
    y0, y1 = float(lo.min()), float(hi.max())
    if y1 - y0 < 1e-12:
        y0, y1 = y0 - 0.5, y1 + 0.5
    x0, x1 = float(xs.min()), float(xs.max())
    if x1 - x0 < 1e-12:
        x0, x1 = x0 - 0.5, x1 + 0.5
    px_, py_ = 0.06 * (x1 - x0), 0.06 * (y1 - y0)           # the points off the frame
    x0, x1, y0, y1 = x0 - px_, x1 + px_, y0 - py_, y1 + py_

    def px(xv, yv):
        return (int(left + (xv - x0) / (x1 - x0) * (w - left - right)),
                int(h - bottom - (yv - y0) / (y1 - y0) * (h - top - bottom)))

    font, dark = cv2.FONT_HERSHEY_SIMPLEX, (40, 40, 40)
    cv2.rectangle(img, (left, top), (w - right, h - bottom), (200, 200, 200), 1)
    for t in np.linspace(y0, y1, 5):
        p = px(x0, t)
        cv2.putText(img, f"{t:.3g}", (5, p[1] + 4), font, 0.4, dark, 1, cv2.LINE_AA)
    pts = []
    for xv, r in zip(xs, rows):
        p, a, b = px(xv, r[2]), px(xv, r[2] - r[3]), px(xv, r[2] + r[3])
        cv2.line(img, a, b, (180, 120, 60), 1, cv2.LINE_AA)
        cv2.circle(img, p, 4, (180, 80, 20), -1, cv2.LINE_AA)
        cv2.putText(img, str(r[0])[:10], (p[0] - 15, h - bottom + 18), font, 0.4, dark, 1, cv2.LINE_AA)
        pts.append(p)
    if len(pts) > 1:
        cv2.polylines(img, [np.array(pts, np.int32)], False, (180, 80, 20), 2, cv2.LINE_AA)
    cv2.putText(img, f"{y} (mean +/- std) vs {x}", (left, 25), font, 0.5, dark, 1, cv2.LINE_AA)
    cv2.putText(img, x, (w // 2 - 40, h - 15), font, 0.5, dark, 1, cv2.LINE_AA)
    return img


def write_report(spec: SweepSpec, grid: list[Cell], latest: dict[str, dict], folder: str | Path) -> list[Path]:
    """Write ``table.md`` and (when there is a metric to draw) ``plot.png`` into ``folder``."""
    folder = Path(folder)
    paths = [write_text_atomic(folder / "table.md", sweep_table(spec, grid, latest))]
    img = sweep_plot(spec, grid, latest)
    if img is not None:
        paths.append(write_image_atomic(folder / "plot.png", img))
    return paths
