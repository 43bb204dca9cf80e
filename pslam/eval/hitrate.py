"""Hit-rate evaluation of the structure predictor (simulated routes and CARMEN logs).

A *run* is a sequence of scans with known sensor poses (:class:`~pslam.eval.prediction_runs.RunData`):
the simulator driven along a route with exact sensors (``noise=False``; ``info["pose"]`` is the true
pose), or a CARMEN log with its corrected poses (:mod:`pslam.eval.prediction_runs`). The map is
built with the SLAM engineer's log-odds :class:`~pslam.agent.slam.occupancy_grid.OccupancyGrid` at
``map_resolution`` (known poses: this evaluates the predictor, not the pose estimate), turned into a
tri-state raster and coarsened to the prediction raster
(:func:`~pslam.core.tristate.downsample_tristate`, ``factor`` and phase ``offset``).
Every ``predict_every`` scans the predictor verifies and predicts.

Metrics (:func:`score`), all on the prediction raster:

* **cell hit rate** (``metrics["hit"]``) — a cell's prediction is the state the layer held for it *when
  the cell was first observed* (as seen by the predictor calls, every ``predict_every`` scans); it is
  compared with the cell's state in the final map (so against later scans).
  Per class: precision of predicted-occupied and predicted-free cells, and overall accuracy.
  *Strict*: exact cell match. *Tolerance 1*: a predicted-occupied cell counts as correct if the map
  has an occupied cell within one cell (8-neighbourhood); a predicted-free cell counts as correct if
  the map cell is free, or occupied within one cell of a predicted-occupied cell (a wall one cell off);
* **against ground truth** (simulation: the world's occupancy raster on the same grid; a CARMEN log:
  the final map of the whole log, where known) — every cell predicted when first observed or still
  predicted at the end: precision per class, recall and IoU per class over the cells that the
  predictor could have predicted (predictable unknown cells inside a processed target window), and
  accuracy;
* **chance** (``metrics["hit"]["chance"]``) — the mix of the cells the predictor could have
  predicted (``attempted``: predictable unknown cells inside a processed target window) that the
  final map knows: the occupied and free shares. A predictor that called every such cell free would
  score the free share as its free precision, so precision minus chance is what a predictor knows
  beyond the building's mix (measured: the network's floor is 0.7-5 points above it on every
  source, docs/learned_predictor.md);
* **hypothesis hit rate** — confirmed / (confirmed + retired);
* **predicted area** (m²) and the share of the final map (observed ∪ predicted) first known by
  prediction.

Not to be confused with the exploration environment's ``info["first_prediction_hit_rate"]``
(:class:`~pslam.tasks.explore_env.PSlamExploreEnv`): there a cell's prediction is the *first* state
ever predicted for it (even by a hypothesis retired since), compared with the state *first
observed*, one number over both classes.

Precision / recall / IoU arithmetic: :mod:`pslam.eval.metrics` (:func:`~pslam.eval.metrics.prf_counts`).
Tables: :mod:`pslam.eval.tables`; the overlay figure: :func:`pslam.eval.visualize.render_overlay`;
registration vs brute force: :mod:`pslam.eval.exactness`.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np

from pslam.agent.prediction.predictor import PredictorConfig, StructurePredictor
from pslam.agent.prediction.wall_alignment import FineMap
from pslam.core.geometry import GridSpec
from pslam.core.tristate import downsample_tristate
from pslam.eval.metrics import chance_counts, fraction, precision_counts, prf_masks
from pslam.eval.prediction_runs import RunData
from pslam.sim.options import dataclass_from


@dataclass(frozen=True)
class EvalConfig:
    """``map_resolution``: SLAM grid cell (m); ``factor``: prediction cell = factor × map cell;
    ``offset``: phase of the coarse grid (fine cells dropped at the low edge, (row, col));
    ``predict_every``: scans between predictor calls; ``usable_range``: beams integrated up to (m);
    ``log_margin``: for a log (no world bounds) the map covers the poses' bounding box plus this
    margin (m); hits farther out are clipped."""

    map_resolution: float = 0.05
    factor: int = 2
    offset: tuple[int, int] = (1, 1)
    predict_every: int = 10
    usable_range: float = 30.0
    log_margin: float = 6.0
    predictor: PredictorConfig = field(default_factory=PredictorConfig)


class HitRecorder:
    """Records, for each cell, the live prediction at the moment the cell is first observed."""

    def __init__(self, shape):
        self.first_pred = np.full(shape, -1, np.int8)
        self.known = np.zeros(shape, bool)
        self.ever_predicted = np.zeros(shape, bool)

    def observe(self, tri, layer_state) -> None:
        known = tri >= 0
        new = known & ~self.known
        m = new & (layer_state >= 0)
        self.first_pred[m] = layer_state[m]
        self.known |= known
        self.ever_predicted |= layer_state >= 0


def chance(attempted, final_tri) -> dict:
    """The occupied / free shares of the ``attempted`` cells that ``final_tri`` knows (module
    docstring), with their counts."""
    known = np.asarray(attempted, bool) & (final_tri >= 0)
    return chance_counts(int(known.sum()), int((known & (final_tri == 1)).sum()))


def score(first_pred, final_tri, final_pred, attempted, spec: GridSpec, layer, gt_occ=None,
          gt_known=None, ever_predicted=None) -> dict:
    """All metrics of the module docstring as a nested dict (fractions in [0, 1], areas in m²).

    ``first_pred``: int8 prediction at first observation (-1 none); ``final_tri``: final map;
    ``final_pred``: int8 layer state at the end; ``attempted``: the recall domain; ``gt_occ``: bool
    ground-truth occupancy (None: use the final map); ``gt_known``: where ground truth is defined
    (default everywhere for a simulated world, the final map's known cells otherwise).
    """
    k1 = np.ones((3, 3), np.uint8)
    a = spec.cell_area
    obs = (first_pred >= 0) & (final_tri >= 0)
    p_occ, p_free = obs & (first_pred == 1), obs & (first_pred == 0)
    m_occ, m_free = final_tri == 1, final_tri == 0
    m_occ_near = cv2.dilate(m_occ.astype(np.uint8), k1).astype(bool)
    pred_occ_any = (first_pred == 1) | (final_pred == 1)
    p_occ_near = cv2.dilate(pred_occ_any.astype(np.uint8), k1).astype(bool)

    def cls(pmask, correct):
        return precision_counts(int(pmask.sum()), int((pmask & correct).sum()))

    strict_occ = cls(p_occ, m_occ)
    strict_free = cls(p_free, m_free)
    tol_occ = cls(p_occ, m_occ_near)
    tol_free = cls(p_free, m_free | (m_occ & p_occ_near))
    n_obs = strict_occ["cells"] + strict_free["cells"]
    hit = {
        "observed_predicted_cells": n_obs,
        "strict": {"occupied": strict_occ, "free": strict_free,
                   "accuracy": fraction(strict_occ["correct"] + strict_free["correct"], n_obs)},
        "tolerance1": {"occupied": tol_occ, "free": tol_free,
                       "accuracy": fraction(tol_occ["correct"] + tol_free["correct"], n_obs)},
        "chance": chance(attempted, final_tri),
    }
    # every prediction: standing when first observed, or still standing at the end
    P = np.where(first_pred >= 0, first_pred, np.where(final_tri < 0, final_pred, -1))
    if gt_occ is None:
        gt_occ = final_tri == 1
        gt_known = final_tri >= 0 if gt_known is None else gt_known
    gt_occ = np.asarray(gt_occ, bool)
    gt_known = np.ones(gt_occ.shape, bool) if gt_known is None else np.asarray(gt_known, bool)
    dom = attempted & gt_known
    Pk = (P >= 0) & gt_known
    gt_occ_near = cv2.dilate(gt_occ.astype(np.uint8), k1).astype(bool)
    po, pf = Pk & (P == 1), Pk & (P == 0)
    occ_s = prf_masks(po, gt_occ, dom)
    free_s = prf_masks(pf, ~gt_occ, dom)
    occ_t = prf_masks(po, gt_occ_near, dom & gt_occ)
    # tolerance: a GT wall cell counts as found when a predicted wall is within one cell
    pnear = cv2.dilate(po.astype(np.uint8), k1).astype(bool)
    occ_t["fn"] = int((gt_occ & dom & ~pnear).sum())
    tp_r = int((gt_occ & dom & pnear).sum())
    occ_t["recall"] = fraction(tp_r, tp_r + occ_t["fn"])
    occ_t["iou"] = float("nan")
    free_t = prf_masks(pf, ~gt_occ | pnear, dom)
    n_p = int(Pk.sum())
    gt = {"predicted_cells": n_p,
          "strict": {"occupied": occ_s, "free": free_s,
                     "accuracy": fraction(occ_s["tp"] + free_s["tp"], n_p)},
          "tolerance1": {"occupied": occ_t, "free": free_t,
                         "accuracy": fraction(occ_t["tp"] + free_t["tp"], n_p)}}
    counts = layer.counts()
    res = counts["confirmed"] + counts["retired"]
    hyp = {"total": len(layer.hypotheses), **counts,
           "hit_rate": fraction(counts["confirmed"], res),
           "mean_psi": float(np.mean([h.psi for h in layer.hypotheses])) if layer.hypotheses else float("nan")}
    n_pred = int((P >= 0).sum())
    final_known = (final_tri >= 0) | (P >= 0)
    area = {"predicted_m2": n_pred * a,
            "predicted_then_observed_m2": n_obs * a,
            "predicted_never_observed_m2": int(((P >= 0) & (final_tri < 0)).sum()) * a,
            "ever_predicted_m2": (int(ever_predicted.sum()) * a) if ever_predicted is not None else float("nan"),
            "final_map_m2": int(final_known.sum()) * a,
            "share_first_known_by_prediction": fraction(n_pred, int(final_known.sum())),
            "attempted_m2": int(attempted.sum()) * a}
    return {"hit": hit, "ground_truth": gt, "hypotheses": hyp, "area": area}


@dataclass
class EvalResult:
    """A finished evaluation: metrics, final rasters and the predictor (for figures)."""

    name: str
    metrics: dict
    spec: GridSpec
    final_tri: np.ndarray
    first_pred: np.ndarray
    final_pred: np.ndarray
    gt_occ: np.ndarray | None
    predictor: StructurePredictor
    run: RunData
    timing: dict
    snapshots: dict = field(default_factory=dict)


def _map_bounds(run: RunData, margin: float) -> tuple:
    if run.bounds is not None:
        return tuple(run.bounds)
    xy = run.poses[:, :2]
    return (float(xy[:, 0].min() - margin), float(xy[:, 1].min() - margin),
            float(xy[:, 0].max() + margin), float(xy[:, 1].max() + margin))


def evaluate_run(run: RunData, config: EvalConfig | None = None, progress=None, gt: str = "auto",
                 keep_snapshots: bool = False) -> EvalResult:
    """Map ``run`` with known poses, predict every ``predict_every`` scans, and :func:`score`.

    ``gt``: ``auto`` = the world's occupancy raster for a simulated run, the final map for a log.
    ``keep_snapshots``: keep the map of every call that scored a target (for
    :func:`~pslam.eval.exactness.exactness_study`).
    """
    from pslam.agent.slam.occupancy_grid import GridConfig, MapStore

    config = config or EvalConfig()
    if len(run) == 0:
        raise ValueError("run has no scans")
    margin = min(config.log_margin, config.usable_range) if run.bounds is None else 0.0
    bounds = _map_bounds(run, margin)
    store = MapStore(GridConfig(resolution=config.map_resolution, bounds=bounds, usable_range=config.usable_range))
    grid = store.new_grid()
    fine_spec = grid.spec
    _, spec = downsample_tristate(np.full((fine_spec.height, fine_spec.width), -1, np.int8), config.factor,
                                  fine_spec, config.offset)
    pred = StructurePredictor(spec, config.predictor)
    rec = HitRecorder(spec.shape)
    t_map = t_pred = 0.0
    n_calls = 0
    tri = None
    snapshots: dict[int, np.ndarray] = {}
    call_s: list[float] = []
    t_all = time.perf_counter()
    for k in range(len(run)):
        t0 = time.perf_counter()
        grid.integrate_scan(run.poses[k], run.ranges[k], run.angles, run.max_range)
        t1 = time.perf_counter()
        t_map += t1 - t0
        if k % config.predict_every == 0 or k == len(run) - 1:
            fine = grid.tri_state()
            tri, _ = downsample_tristate(fine, config.factor, None, config.offset)
            rec.observe(tri, pred.layer.state)
            t2 = time.perf_counter()
            sr = pred.step(tri, run.poses[k, :2], k, FineMap(fine, config.factor, config.offset))
            call_s.append(time.perf_counter() - t2)
            t_pred += call_s[-1]
            n_calls += 1
            if keep_snapshots and any(a.predictable is not None for a in sr.attempts):
                snapshots[k] = tri.copy()
        if progress is not None:
            progress(1)
    # final observation and verification pass
    rec.observe(tri, pred.layer.state)
    pred.layer.verify(tri, len(run))
    gt_occ = None
    if gt == "auto" and run.world is not None:
        gt_occ, _ = run.world.occupancy_raster(spec=spec)
    metrics = score(rec.first_pred, tri, pred.layer.state, pred.attempted, spec, pred.layer, gt_occ,
                    ever_predicted=rec.ever_predicted)
    timing = {"scans": len(run), "predict_calls": n_calls, "map_s": t_map, "predict_s": t_pred,
              "predict_ms_per_scan": 1000.0 * t_pred / len(run),
              "predict_ms_per_call": 1000.0 * t_pred / max(n_calls, 1),
              "predict_call_ms_p50": 1000.0 * float(np.percentile(call_s, 50)) if call_s else float("nan"),
              "predict_call_ms_p95": 1000.0 * float(np.percentile(call_s, 95)) if call_s else float("nan"),
              "predict_call_ms_max": 1000.0 * float(np.max(call_s)) if call_s else float("nan"),
              "calls_per_scan": n_calls / len(run),
              "wall_s": time.perf_counter() - t_all, **{f"predictor_{k}": v for k, v in pred.timing.items()}}
    metrics["timing"] = timing
    if pred.learned is not None and pred.learned.calibrators:
        metrics["calibration"] = pred.learned.calibration_report()
    metrics["config"] = {"map_resolution": config.map_resolution, "prediction_resolution": spec.resolution,
                         "offset": list(config.offset), "predict_every": config.predict_every,
                         "window_m": config.predictor.window_m, "psi_threshold": config.predictor.psi_threshold,
                         "method": config.predictor.method,
                         "ground_truth": "world occupancy raster" if gt_occ is not None else "final map",
                         "predictor": asdict(config.predictor)}
    metrics["run"] = {"name": run.name, "scans": len(run), **run.meta}
    return EvalResult(run.name, metrics, spec, tri, rec.first_pred, pred.layer.state.copy(), gt_occ, pred, run,
                      timing, snapshots)


def hitrate_config(*, every: int = 10, psi: float | None = None, window: float | None = None,
                   include_walls: bool = False, predictor: dict | None = None, phase: int | None = None,
                   log: bool = False) -> EvalConfig:
    """The :class:`EvalConfig` of ``pslam eval`` options: predictor calls every ``every`` scans,
    ``psi`` (Ψ threshold), ``window`` (d_s, m), ``include_walls`` (occupied frontiers too) and
    further ``predictor`` overrides on the :class:`PredictorConfig` defaults; the coarse-grid
    ``phase`` (default 1 for a simulated world, 0 for a ``log``). ``ValueError`` for a bad value."""
    over = {}
    if psi is not None:
        over["psi_threshold"] = psi
    if window is not None:
        over["window_m"] = window
    if include_walls:
        over["include_occupied_frontiers"] = True
    over.update(predictor or {})
    pc = dataclass_from(PredictorConfig, over, "predictor")
    if every < 1:
        raise ValueError(f"--every must be >= 1, got {every}")
    offset = (0, 0) if log else (1, 1)
    if phase is not None:
        offset = (phase, phase)
    return EvalConfig(predict_every=every, offset=offset, predictor=pc)


#: The options of one hit-rate run (a cell of ``pslam eval hitrate`` or of a ``hitrate`` sweep) and
#: their defaults (``pslam eval``'s).
HITRATE_CELL = {"world": "office", "every": 10, "psi": None, "window": None, "include_walls": False, "phase": None,
                "predictor": {}, "route": None, "max_steps": 8000, "max_scans": None, "stride": 1}


def hitrate_cell(cell: dict) -> dict:
    """The metrics of one hit-rate run from its plain-data description (:data:`HITRATE_CELL`'s
    keys; ``world``: any source of :func:`pslam.eval.sources.load_source`), JSON-ready (NaN: ``None``)."""
    from pslam.eval.sources import load_source
    from pslam.io.json_out import json_safe

    c = {**HITRATE_CELL, **cell}
    run = load_source(c["world"], max_scans=c["max_scans"], stride=c["stride"], max_steps=c["max_steps"],
                      route=c["route"])
    config = hitrate_config(every=c["every"], psi=c["psi"], window=c["window"], include_walls=c["include_walls"],
                            predictor=c["predictor"], phase=c["phase"], log=run.world is None)
    res = evaluate_run(run, config)
    return {"name": res.name, **json_safe(res.metrics)}
