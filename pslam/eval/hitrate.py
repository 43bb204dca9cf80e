"""Hit-rate evaluation of the structure predictor (simulated routes and CARMEN logs).

A *run* is a sequence of scans with known sensor poses (:class:`RunData`): the simulator driven
along a route with exact sensors (``noise=False``; ``info["pose"]`` is the true pose), or a CARMEN
log with its corrected poses. The map is built with the SLAM engineer's log-odds
:class:`~pslam.agent.slam.occupancy_grid.OccupancyGrid` at ``map_resolution`` (known poses: this
evaluates the predictor, not the pose estimate), turned into a tri-state raster and coarsened to the
prediction raster (:func:`~pslam.agent.prediction.predictor.downsample_tristate`, ``factor`` and phase
``offset``). Every ``predict_every`` scans the predictor verifies and predicts.

Metrics (:func:`score`), all on the prediction raster:

* **cell hit rate** — a cell's prediction is the state the layer held for it *when the cell was first
  observed*; it is compared with the cell's state in the final map (so against later scans).
  Per class: precision of predicted-occupied and predicted-free cells, and overall accuracy.
  *Strict*: exact cell match. *Tolerance 1*: a predicted-occupied cell counts as correct if the map
  has an occupied cell within one cell (8-neighbourhood); a predicted-free cell counts as correct if
  the map cell is free, or occupied within one cell of a predicted-occupied cell (a wall one cell off);
* **against ground truth** (simulation: the world's occupancy raster on the same grid; a CARMEN log:
  the final map of the whole log, where known) — every cell predicted when first observed or still
  predicted at the end: precision per class, recall and IoU per class over the cells that the
  predictor could have predicted (predictable unknown cells inside a processed target window), and
  accuracy;
* **hypothesis hit rate** — confirmed / (confirmed + retired);
* **predicted area** (m²) and the share of the final map (observed ∪ predicted) first known by
  prediction.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from pslam.agent.prediction.predictor import PredictorConfig, StructurePredictor, downsample_tristate
from pslam.core.geometry import GridSpec


# ====================================================================== runs
@dataclass
class RunData:
    """Scans with known poses. ``poses``: ``(N, 3)`` sensor poses (x, y, θ; world frame, m, rad);
    ``ranges``: ``(N, B)`` metres (``>= max_range`` = no return, 0 = invalid); ``angles``: ``(B,)``
    beam angles (rad, CCW from the sensor heading). ``world``: the simulated world (for ground truth)
    or None. ``bounds``: ``(xmin, ymin, xmax, ymax)`` for a fixed map extent, or None."""

    name: str
    poses: np.ndarray
    ranges: np.ndarray
    angles: np.ndarray
    max_range: float
    world: object | None = None
    bounds: tuple | None = None
    route: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.poses)


def _fallback_route(world) -> np.ndarray:
    """Used when neither ``world.routes["tour"]`` nor ``generator.tour_route`` exists: for the
    built-in office only, a hand-made tour visiting the rooms in corridor order."""
    if world.name != "office":
        raise ValueError(f"world {world.name!r} has no 'tour' route; pass waypoints")

    def visit(xd, side, x0):
        yd = 9.0 if side < 0 else 11.0
        yc = yd + side * 2.5
        return [(xd, yd - side * 0.6), (xd, yd + side * 0.9), (x0 + 2.0, yc), (x0 + 2.0, yd + side * 4.0),
                (x0 + 1.0, yc), (xd, yd + side * 0.9), (xd, yd - side * 0.6)]

    wp = [(1.0, 10.0)]
    for xd, side, x0 in [(0.875, -1, 0), (0.875, 1, 0), (4.875, -1, 4), (4.875, 1, 4), (11.125, -1, 8),
                         (12.875, -1, 12), (12.875, 1, 12), (19.125, -1, 16), (19.125, 1, 16),
                         (20.875, -1, 20), (20.875, 1, 20)]:
        wp += visit(xd, side, x0)
    wp += [(23.0, 10.0), (1.0, 10.0)]
    return np.array(wp, float)


def route_of(world, name: str | None = None) -> tuple[np.ndarray, str]:
    """The route to drive in ``world``: ``world.routes[name]`` if given, else its ``tour`` route, else
    its first route, else (built-in office only) :func:`_fallback_route`."""
    routes = getattr(world, "routes", None) or {}
    if name is not None:
        if name not in routes:
            raise ValueError(f"world {world.name!r} has no route {name!r} (routes: {', '.join(routes) or 'none'})")
        return np.asarray(routes[name], float), f"world.routes[{name!r}]"
    if "tour" in routes:
        return np.asarray(routes["tour"], float), "world.routes['tour']"
    if routes:
        k = next(iter(routes))
        return np.asarray(routes[k], float), f"world.routes[{k!r}]"
    return _fallback_route(world), "hitrate._fallback_route"


def simulate_run(world="office", waypoints=None, lidar: dict | None = None, max_steps: int = 8000,
                 seed: int = 0, progress=None, route: str | None = None) -> RunData:
    """Drive ``world`` (name, path, or :class:`~pslam.sim.world.world.World`) along ``waypoints``
    (default :func:`route_of`) with the :class:`~pslam.sim.drivers.WaypointFollower` and exact
    sensors; record the true poses and the lidar ranges of every step (including the reset scan)."""
    from pslam.sim.drivers import WaypointFollower
    from pslam.sim.slam_env import PSlamEnv

    env = PSlamEnv(world, config={"noise": False, "lidar": dict(lidar or {})})
    route_src = "given"
    if waypoints is None:
        waypoints, route_src = route_of(env.world, route)
    waypoints = np.asarray(waypoints, float)
    drv = WaypointFollower(waypoints)
    obs, info = env.reset(seed=seed)
    poses, ranges = [info["pose"].copy()], [obs["lidar_ranges"].copy()]
    n = 0
    while not drv.done and n < max_steps:
        obs, _, _, _, info = env.step(drv(obs, info))
        poses.append(info["pose"].copy())
        ranges.append(obs["lidar_ranges"].copy())
        n += 1
        if progress is not None:
            progress(1)
    cfg = env.lidar.config
    return RunData(env.world.name, np.array(poses), np.array(ranges, np.float64), cfg.angles(),
                   float(cfg.range_max), env.world, tuple(env.world.bounds), waypoints,
                   {"route": route_src, "steps": n, "route_finished": bool(drv.done),
                    "lidar": {"num_beams": cfg.num_beams, "fov_deg": cfg.fov_deg, "range_max": cfg.range_max}})


def carmen_run(path, max_scans: int | None = None, stride: int = 1, drop_no_return: bool = True) -> RunData:
    """A CARMEN log's laser scans with the poses they carry (corrected logs: the corrected poses).

    ``drop_no_return``: beams at or beyond the max range ("no return": glass, open doors, far
    space) are marked invalid (0) instead of clearing the map along their whole length, so that
    a window or an open door does not paint a fan of free space outside the building.
    """
    from pslam.io.carmen import read_carmen

    if int(stride) < 1:
        raise ValueError(f"stride must be >= 1, got {stride!r}")
    log = read_carmen(path, max_scans=max_scans)
    scans = log.scans[::int(stride)]
    n_beams = {len(s.ranges) for s in scans}
    if len(n_beams) != 1:
        raise ValueError(f"{path}: scans with different beam counts {sorted(n_beams)} are not supported")
    s0 = scans[0]
    name = Path(path).name.split(".")[0]
    ranges = np.array([s.ranges for s in scans], float)
    n_nr = int((ranges >= s0.max_range).sum())
    if drop_no_return:
        ranges[ranges >= s0.max_range] = 0.0
    return RunData(name, np.array([s.pose for s in scans], float), ranges,
                   np.asarray(s0.angles, float), float(s0.max_range), None, None, None,
                   {"scans": len(scans), "stride": stride, "no_return_beams": n_nr,
                    "no_return_dropped": bool(drop_no_return)})


# ====================================================================== evaluation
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


def _prf(pred, truth, domain) -> dict:
    tp = int((pred & truth).sum())
    fp = int((pred & ~truth).sum())
    fn = int((truth & domain & ~pred).sum())
    return {"tp": tp, "fp": fp, "fn": fn,
            "precision": tp / (tp + fp) if tp + fp else float("nan"),
            "recall": tp / (tp + fn) if tp + fn else float("nan"),
            "iou": tp / (tp + fp + fn) if tp + fp + fn else float("nan")}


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
        n = int(pmask.sum())
        c = int((pmask & correct).sum())
        return {"cells": n, "correct": c, "precision": c / n if n else float("nan")}

    strict_occ = cls(p_occ, m_occ)
    strict_free = cls(p_free, m_free)
    tol_occ = cls(p_occ, m_occ_near)
    tol_free = cls(p_free, m_free | (m_occ & p_occ_near))
    n_obs = strict_occ["cells"] + strict_free["cells"]
    hit = {
        "observed_predicted_cells": n_obs,
        "strict": {"occupied": strict_occ, "free": strict_free,
                   "accuracy": (strict_occ["correct"] + strict_free["correct"]) / n_obs if n_obs else float("nan")},
        "tolerance1": {"occupied": tol_occ, "free": tol_free,
                       "accuracy": (tol_occ["correct"] + tol_free["correct"]) / n_obs if n_obs else float("nan")},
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
    occ_s = _prf(po, gt_occ, dom)
    free_s = _prf(pf, ~gt_occ, dom)
    occ_t = _prf(po, gt_occ_near, dom & gt_occ)
    # tolerance: a GT wall cell counts as found when a predicted wall is within one cell
    pnear = cv2.dilate(po.astype(np.uint8), k1).astype(bool)
    occ_t["fn"] = int((gt_occ & dom & ~pnear).sum())
    tp_r = int((gt_occ & dom & pnear).sum())
    occ_t["recall"] = tp_r / (tp_r + occ_t["fn"]) if tp_r + occ_t["fn"] else float("nan")
    occ_t["iou"] = float("nan")
    free_t = _prf(pf, ~gt_occ | pnear, dom)
    n_p = int(Pk.sum())
    gt = {"predicted_cells": n_p,
          "strict": {"occupied": occ_s, "free": free_s,
                     "accuracy": (occ_s["tp"] + free_s["tp"]) / n_p if n_p else float("nan")},
          "tolerance1": {"occupied": occ_t, "free": free_t,
                         "accuracy": (occ_t["tp"] + free_t["tp"]) / n_p if n_p else float("nan")}}
    counts = layer.counts()
    res = counts["confirmed"] + counts["retired"]
    hyp = {"total": len(layer.hypotheses), **counts,
           "hit_rate": counts["confirmed"] / res if res else float("nan"),
           "mean_psi": float(np.mean([h.psi for h in layer.hypotheses])) if layer.hypotheses else float("nan")}
    n_pred = int((P >= 0).sum())
    final_known = (final_tri >= 0) | (P >= 0)
    area = {"predicted_m2": n_pred * a,
            "predicted_then_observed_m2": n_obs * a,
            "predicted_never_observed_m2": int(((P >= 0) & (final_tri < 0)).sum()) * a,
            "ever_predicted_m2": (int(ever_predicted.sum()) * a) if ever_predicted is not None else float("nan"),
            "final_map_m2": int(final_known.sum()) * a,
            "share_first_known_by_prediction": n_pred / int(final_known.sum()) if final_known.any() else float("nan"),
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


def evaluate_run(run: RunData, cfg: EvalConfig | None = None, progress=None, gt: str = "auto",
                 keep_snapshots: bool = False) -> EvalResult:
    """Map ``run`` with known poses, predict every ``predict_every`` scans, and :func:`score`.

    ``gt``: ``auto`` = the world's occupancy raster for a simulated run, the final map for a log.
    ``keep_snapshots``: keep the map of every call that scored a target (for :func:`exactness_study`).
    """
    from pslam.agent.slam.occupancy_grid import GridConfig, MapStore

    cfg = cfg or EvalConfig()
    if len(run) == 0:
        raise ValueError("run has no scans")
    margin = min(cfg.log_margin, cfg.usable_range) if run.bounds is None else 0.0
    bounds = _map_bounds(run, margin)
    store = MapStore(GridConfig(resolution=cfg.map_resolution, bounds=bounds, usable_range=cfg.usable_range))
    grid = store.new_grid()
    fine_spec = grid.spec
    _, spec = downsample_tristate(np.full((fine_spec.height, fine_spec.width), -1, np.int8), cfg.factor,
                                  fine_spec, cfg.offset)
    pred = StructurePredictor(spec, cfg.predictor)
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
        if k % cfg.predict_every == 0 or k == len(run) - 1:
            tri, _ = downsample_tristate(grid.tri_state(), cfg.factor, None, cfg.offset)
            rec.observe(tri, pred.layer.state)
            t2 = time.perf_counter()
            sr = pred.step(tri, run.poses[k, :2], k)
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
    metrics["config"] = {"map_resolution": cfg.map_resolution, "prediction_resolution": spec.resolution,
                         "offset": list(cfg.offset), "predict_every": cfg.predict_every,
                         "window_m": cfg.predictor.window_m, "psi_threshold": cfg.predictor.psi_threshold,
                         "ground_truth": "world occupancy raster" if gt_occ is not None else "final map"}
    metrics["run"] = {"name": run.name, "scans": len(run), **run.meta}
    return EvalResult(run.name, metrics, spec, tri, rec.first_pred, pred.layer.state.copy(), gt_occ, pred, run,
                      timing, snapshots)


# ====================================================================== exactness
def exactness_study(result: EvalResult, n_targets: int, rng: np.random.Generator, rotations_deg=None,
                    subcell: int = 1, progress=None) -> dict:
    """Registration vs brute force on ``n_targets`` target windows drawn (with ``rng``) from the
    scored attempts of an :func:`evaluate_run` made with ``keep_snapshots=True``.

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


# ====================================================================== figures and tables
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


def _f(v, pct=True) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "  n/a"
    return f"{100 * v:5.1f}" if pct else f"{v:7.1f}"


def pooled(metrics: list[dict]) -> dict:
    """Pool several runs' metrics by summing their cell and hypothesis counts (micro-average), in
    the layout :func:`table_row` reads."""
    def cls(path):
        n = sum(_get(m, path + ["cells"]) for m in metrics)
        c = sum(_get(m, path + ["correct"]) for m in metrics)
        return {"cells": n, "correct": c, "precision": c / n if n else float("nan")}

    def prf(path):
        tp = sum(_get(m, path + ["tp"]) for m in metrics)
        fp = sum(_get(m, path + ["fp"]) for m in metrics)
        fn = sum(_get(m, path + ["fn"]) for m in metrics)
        return {"tp": tp, "fp": fp, "fn": fn, "precision": tp / (tp + fp) if tp + fp else float("nan"),
                "recall": tp / (tp + fn) if tp + fn else float("nan"),
                "iou": tp / (tp + fp + fn) if tp + fp + fn else float("nan")}

    hit, gt = {}, {}
    for mode in ("strict", "tolerance1"):
        o, f = cls(["hit", mode, "occupied"]), cls(["hit", mode, "free"])
        n = o["cells"] + f["cells"]
        hit[mode] = {"occupied": o, "free": f, "accuracy": (o["correct"] + f["correct"]) / n if n else float("nan")}
        o, f = prf(["ground_truth", mode, "occupied"]), prf(["ground_truth", mode, "free"])
        n = sum(m["ground_truth"]["predicted_cells"] for m in metrics)
        gt[mode] = {"occupied": o, "free": f, "accuracy": (o["tp"] + f["tp"]) / n if n else float("nan")}
    hit["observed_predicted_cells"] = sum(m["hit"]["observed_predicted_cells"] for m in metrics)
    gt["predicted_cells"] = sum(m["ground_truth"]["predicted_cells"] for m in metrics)
    hy = {k: sum(m["hypotheses"][k] for m in metrics) for k in ("total", "active", "confirmed", "retired")}
    res = hy["confirmed"] + hy["retired"]
    hy["hit_rate"] = hy["confirmed"] / res if res else float("nan")
    area = {k: sum(m["area"][k] for m in metrics) for k in ("predicted_m2", "predicted_then_observed_m2",
                                                            "predicted_never_observed_m2", "final_map_m2",
                                                            "attempted_m2")}
    area["share_first_known_by_prediction"] = (area["predicted_m2"] / area["final_map_m2"]
                                               if area["final_map_m2"] else float("nan"))
    return {"hit": hit, "ground_truth": gt, "hypotheses": hy, "area": area}


def _get(d, path):
    for k in path:
        d = d[k]
    return d


def table_header() -> str:
    return ("| run | occ prec | free prec | accuracy | occ prec tol1 | accuracy tol1 | GT occ prec / rec / IoU "
            "| GT free prec / rec | hyp conf/ret (rate) | predicted m² | share |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|")


def table_row(name: str, m: dict) -> str:
    h, g, y, a = m["hit"], m["ground_truth"], m["hypotheses"], m["area"]
    return (f"| {name} | {_f(h['strict']['occupied']['precision'])} ({h['strict']['occupied']['cells']}) "
            f"| {_f(h['strict']['free']['precision'])} ({h['strict']['free']['cells']}) "
            f"| {_f(h['strict']['accuracy'])} | {_f(h['tolerance1']['occupied']['precision'])} "
            f"| {_f(h['tolerance1']['accuracy'])} "
            f"| {_f(g['strict']['occupied']['precision'])} / {_f(g['strict']['occupied']['recall'])} / "
            f"{_f(g['strict']['occupied']['iou'])} "
            f"| {_f(g['strict']['free']['precision'])} / {_f(g['strict']['free']['recall'])} "
            f"| {y['confirmed']}/{y['retired']} ({_f(y['hit_rate'])}) | {a['predicted_m2']:.1f} "
            f"| {_f(a['share_first_known_by_prediction'])} |")
