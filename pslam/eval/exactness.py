"""Exactness of the predictor's registration: :func:`exactness_study` compares it with a brute-force
search over every placement, on targets of a finished :func:`~pslam.eval.hitrate.evaluate_run`."""
from __future__ import annotations

import math
import time

import numpy as np

from pslam.eval.hitrate import EvalResult


def exactness_study(result: EvalResult, n_targets: int, rng: np.random.Generator, rotations_deg=None,
                    subcell: int = 1, progress=None) -> dict:
    """Registration vs brute force on ``n_targets`` target windows drawn (with ``rng``) from the
    scored attempts of an :func:`~pslam.eval.hitrate.evaluate_run` made with ``keep_snapshots=True``.

    Both searches run on the map of the call that produced the target, with the same acceptance
    tests. Brute force: every integer placement (or 1/``subcell`` cell) × ``rotations_deg``
    (default 0..359 in 1° steps), :func:`~pslam.agent.prediction.registration.brute_force_search`. Per target:
    Ψ of both, their ratio, both times. Ψ_reg can exceed Ψ_bf: registration's translations and
    rotations are continuous.
    """
    from pslam.agent.prediction.features import extract_features
    from pslam.agent.prediction.registration import brute_force_search, register

    pred = result.predictor
    cand = [a for a in pred.attempts if a.predictable is not None and a.step in result.snapshots]
    if not cand:
        raise ValueError("no scored target with a stored map: run evaluate_run(..., keep_snapshots=True)")
    idx = rng.choice(len(cand), size=min(int(n_targets), len(cand)), replace=False)
    rows = []
    feats = {}
    for i in sorted(idx):
        a = cand[i]
        tri = result.snapshots[a.step]
        if a.step not in feats:
            feats[a.step] = extract_features(tri == 1, pred.config.features)
        f = feats[a.step]
        r0, c0, h, w = a.window
        xy = f.corners.xy
        inwin = (xy[:, 0] >= c0) & (xy[:, 0] < c0 + w) & (xy[:, 1] >= r0) & (xy[:, 1] < r0 + h)
        t0 = time.perf_counter()
        reg = register(tri, a.window, f.corners.subset(inwin), f.corners, a.predictable, pred.reg_config)
        t1 = time.perf_counter()
        bf = brute_force_search(tri, a.window, a.predictable, rotations_deg, pred.reg_config, subcell)
        t2 = time.perf_counter()
        rows.append({"step": a.step, "target": list(a.target), "psi_reg": reg.psi, "psi_bf": bf.psi,
                     "reg_ms": 1000 * (t1 - t0), "bf_ms": 1000 * (t2 - t1),
                     "reg_candidates": reg.n_candidates, "bf_candidates": bf.n_candidates,
                     "reg_theta_deg": None if reg.transform is None else math.degrees(reg.transform.theta) % 360,
                     "bf_theta_deg": None if bf.transform is None else math.degrees(bf.transform.theta) % 360})
        if progress is not None:
            progress(1)
    pr = np.array([r["psi_reg"] for r in rows])
    pb = np.array([r["psi_bf"] for r in rows])
    both = pb > 0
    ratio = np.where(both, pr / np.where(both, pb, 1), np.nan)
    tr = np.array([r["reg_ms"] for r in rows])
    tb = np.array([r["bf_ms"] for r in rows])
    thr = pred.config.psi_threshold
    summary = {"targets": len(rows), "rotations": "0..359 step 1 deg" if rotations_deg is None else
               f"{len(np.atleast_1d(rotations_deg))} rotations", "subcell": subcell,
               "bf_found": int(both.sum()), "reg_found": int((pr > 0).sum()),
               "ratio_mean": float(np.nanmean(ratio)) if both.any() else float("nan"),
               "ratio_median": float(np.nanmedian(ratio)) if both.any() else float("nan"),
               "ratio_p10": float(np.nanpercentile(ratio, 10)) if both.any() else float("nan"),
               "reg_within_0.05": float(np.mean(pr[both] >= pb[both] - 0.05)) if both.any() else float("nan"),
               "reg_at_or_above_bf": float(np.mean(pr[both] >= pb[both] - 1e-9)) if both.any() else float("nan"),
               "same_decision_at_threshold": float(np.mean((pr >= thr) == (pb >= thr))),
               "psi_threshold": thr,
               "reg_ms_median": float(np.median(tr)), "bf_ms_median": float(np.median(tb)),
               "speedup_median": float(np.median(tb / np.maximum(tr, 1e-6))),
               "speedup_total": float(tb.sum() / max(tr.sum(), 1e-9))}
    return {"summary": summary, "rows": rows}


#: Header of the exactness table (:func:`exactness_row`, :func:`exactness_pooled_row`).
EXACTNESS_HEADER = ["| source | targets | Ψ_reg / Ψ_bf mean (median, p10) | reg ≥ bf − 0.05 | same accept/reject | "
                    "reg ms (median) | brute force ms (median) | speed-up (total time) |",
                    "|---|---|---|---|---|---|---|---|"]


def exactness_row(name: str, summary: dict) -> str:
    """One source's row of the exactness table from its :func:`exactness_study` ``summary``."""
    s = summary
    return (f"| {name} | {s['targets']} | {s['ratio_mean']:.3f} ({s['ratio_median']:.3f}, {s['ratio_p10']:.3f}) "
            f"| {100 * s['reg_within_0.05']:.0f} % | {100 * s['same_decision_at_threshold']:.0f} % "
            f"| {s['reg_ms_median']:.1f} | {s['bf_ms_median']:.0f} | {s['speedup_total']:.0f}× |")


def exactness_pooled_row(rows: list[dict], psi_threshold: float) -> str:
    """The ``all`` row over every source's per-target ``rows`` (Ψ ratios over targets brute force
    found anything for; the same accept/reject decision at ``psi_threshold``)."""
    pr = np.array([r["psi_reg"] for r in rows])
    pb = np.array([r["psi_bf"] for r in rows])
    ok = pb > 0
    ratio = pr[ok] / pb[ok]
    tr = np.array([r["reg_ms"] for r in rows])
    tb = np.array([r["bf_ms"] for r in rows])
    same = np.mean((pr >= psi_threshold) == (pb >= psi_threshold))
    return (f"| all | {len(rows)} | {ratio.mean():.3f} ({np.median(ratio):.3f}, {np.percentile(ratio, 10):.3f}) "
            f"| {100 * np.mean(pr[ok] >= pb[ok] - 0.05):.0f} % | {100 * same:.0f} % "
            f"| {np.median(tr):.1f} | {np.median(tb):.0f} | {tb.sum() / tr.sum():.0f}× |")
