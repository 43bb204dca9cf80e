"""Markdown tables of the prediction hit rates (:func:`pslam.eval.hitrate.score` metrics):
:func:`table_header` / :func:`table_row` (percentages, cell counts in brackets; *chance*: the
occupied / free shares of the cells the predictor could have predicted, to read the precisions
against) and :func:`pooled`
(several runs' metrics micro-averaged into one row)."""
from __future__ import annotations

import math

from pslam.eval.metrics import chance_counts, fraction, precision_counts, prf_counts


def _f(v, pct=True) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "  n/a"
    return f"{100 * v:5.1f}" if pct else f"{v:7.1f}"


def pooled(metrics: list[dict]) -> dict:
    """Pool several runs' metrics by summing their cell and hypothesis counts (micro-average), in
    the layout :func:`table_row` reads."""
    def total(path):
        return sum(_get(m, path) for m in metrics)

    def cls(path):
        return precision_counts(total(path + ["cells"]), total(path + ["correct"]))

    def prf(path):
        return prf_counts(total(path + ["tp"]), total(path + ["fp"]), total(path + ["fn"]))

    hit, gt = {}, {}
    for mode in ("strict", "tolerance1"):
        o, f = cls(["hit", mode, "occupied"]), cls(["hit", mode, "free"])
        n = o["cells"] + f["cells"]
        hit[mode] = {"occupied": o, "free": f, "accuracy": fraction(o["correct"] + f["correct"], n)}
        o, f = prf(["ground_truth", mode, "occupied"]), prf(["ground_truth", mode, "free"])
        n = sum(m["ground_truth"]["predicted_cells"] for m in metrics)
        gt[mode] = {"occupied": o, "free": f, "accuracy": fraction(o["tp"] + f["tp"], n)}
    hit["observed_predicted_cells"] = sum(m["hit"]["observed_predicted_cells"] for m in metrics)
    hit["chance"] = chance_counts(total(["hit", "chance", "cells"]), total(["hit", "chance", "occupied_cells"]))
    gt["predicted_cells"] = sum(m["ground_truth"]["predicted_cells"] for m in metrics)
    hy = {k: sum(m["hypotheses"][k] for m in metrics) for k in ("total", "active", "confirmed", "retired")}
    res = hy["confirmed"] + hy["retired"]
    hy["hit_rate"] = fraction(hy["confirmed"], res)
    area = {k: sum(m["area"][k] for m in metrics) for k in ("predicted_m2", "predicted_then_observed_m2",
                                                            "predicted_never_observed_m2", "final_map_m2",
                                                            "attempted_m2")}
    area["share_first_known_by_prediction"] = fraction(area["predicted_m2"], area["final_map_m2"])
    return {"hit": hit, "ground_truth": gt, "hypotheses": hy, "area": area}


def _get(d, path):
    for k in path:
        d = d[k]
    return d


def table_header() -> str:
    return ("| run | occ prec | free prec | chance occ / free | accuracy | occ prec tol1 | accuracy tol1 "
            "| GT occ prec / rec / IoU | GT free prec / rec | hyp conf/ret (rate) | predicted m² | share |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|")


def table_row(name: str, m: dict) -> str:
    h, g, y, a = m["hit"], m["ground_truth"], m["hypotheses"], m["area"]
    return (f"| {name} | {_f(h['strict']['occupied']['precision'])} ({h['strict']['occupied']['cells']}) "
            f"| {_f(h['strict']['free']['precision'])} ({h['strict']['free']['cells']}) "
            f"| {_f(h['chance']['occupied'])} / {_f(h['chance']['free'])} "
            f"| {_f(h['strict']['accuracy'])} | {_f(h['tolerance1']['occupied']['precision'])} "
            f"| {_f(h['tolerance1']['accuracy'])} "
            f"| {_f(g['strict']['occupied']['precision'])} / {_f(g['strict']['occupied']['recall'])} / "
            f"{_f(g['strict']['occupied']['iou'])} "
            f"| {_f(g['strict']['free']['precision'])} / {_f(g['strict']['free']['recall'])} "
            f"| {y['confirmed']}/{y['retired']} ({_f(y['hit_rate'])}) | {a['predicted_m2']:.1f} "
            f"| {_f(a['share_first_known_by_prediction'])} |")
