"""Experiments that compare agents (``pslam compare``).

* :func:`compare_explorers`: plain vs prediction-aware frontier exploration over worlds and seeds.
  Each episode runs in the exploration environment with the P-SLAM agent inside and no
  termination at the coverage goal, until the explorer has no frontier left or the step limit.
  Metrics per episode (:meth:`pslam.eval.episodes.EpisodeResult.metrics`): travel (true path
  length, m) and steps to 85 % / 90 % of the reachable floor covered by the combined map
  (observed ∪ predicted), *correctly* covered by it (its state agrees with the ground truth), and
  covered by the observed map alone; final coverage, ATE, hit rates. The table gives mean ± std
  over episodes and the travel saving of the prediction-aware explorer (only where every episode
  of both explorers reached the level).
* :func:`compare_filters`: P-SLAM (S2 on) vs plain RBPF (S2 weight 0, same seed and sensor
  stream) along each world's ``tour`` route (else its first): ATE and occupied-cell IoU (1-cell tolerance, over
  the observed cells).

Each episode or drive is one *cell*: :func:`explore_episode` / :func:`filter_run` build it from a
plain-data dict, so the comparisons (and ``pslam sweep``) can run the cells on any executor of
:mod:`pslam.experiments.engine` (``executor=``; default: one after the other here) with the same
numbers.
"""
from __future__ import annotations

import numpy as np


def explore_env_for(world: str) -> tuple[str, dict]:
    """``(env id, gym.make kwargs)`` of the exploration env of ``world`` (``"random"``: a
    generated office per seed; ``gen:N``: the generated office of generator seed N; else a built-in
    name, world file or ROS map YAML)."""
    from pslam.eval.sources import world_of

    if world == "random":
        return "PSlam/RandomOffice-Explore-v0", {}
    return "PSlam/Office-Explore-v0", {"world": world_of(world)}


def _serial_map(fn, args, progress=None) -> list:
    return [fn(a) for a in args]


def _cells_map(executor):
    """``(map(fn, args, progress), cells show their own progress bars)`` of an executor
    (:mod:`pslam.experiments.engine`; ``None``: serial in this process)."""
    if executor is None:
        return _serial_map, True
    return executor.map, not executor.parallel


def explore_episode(cell: dict) -> dict:
    """The metrics of one exploration episode, built from its plain-data description (one cell
    of ``compare explorers`` or of an ``explore`` sweep): ``world``, ``explorer``, ``seed``,
    ``particles``, ``max_steps``, ``psi_trust``, ``psi_trust_chained``, ``predict_every`` (None:
    the env's), ``predictor`` (PredictorConfig overrides), ``env`` (further explore-env config),
    ``progress`` (a step bar)."""
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)
    from pslam.eval.episodes import run_exploration

    env_id, kwargs = explore_env_for(cell["world"])
    config = {"particles": cell["particles"], "coverage_goal": 1.0, **(cell.get("env") or {})}
    if cell.get("predict_every"):
        config["predict_every"] = cell["predict_every"]
    if cell.get("predictor"):
        config["predictor"] = cell["predictor"]
    env = gym.make(env_id, config=config, max_episode_steps=cell["max_steps"], **kwargs)
    try:
        res = run_exploration(env, cell["explorer"], seed=cell["seed"], psi_trust=cell.get("psi_trust", 0.8),
                              progress=bool(cell.get("progress")), psi_trust_chained=cell.get("psi_trust_chained"))
    finally:
        env.close()
    return res.metrics()


def _fmt(stat: dict, digits: int = 1) -> str:
    if stat["mean"] is None:
        return "n/a"
    s = f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"
    return s + (f" ({stat['missing']} never)" if stat["missing"] else "")


def compare_explorers(worlds, seeds, *, particles: int = 30, max_steps: int = 4000, psi_trust: float = 0.8,
                      psi_trust_chained: float | None = None, predict_every: int | None = None,
                      predictor: dict | None = None, executor=None) -> tuple[list[str], dict]:
    """Run both explorers on every world × seed; ``(markdown table lines, per-episode metrics by
    world and explorer)``. ``executor``: where the episodes run (:mod:`pslam.experiments.engine`;
    default: one after the other here); every episode is seeded on its own, so the numbers are
    the same wherever they run."""
    from pslam.eval.episodes import summarize

    explorers = ("frontier", "prediction-aware")
    map_cells, progress = _cells_map(executor)
    cells = [{"world": world, "explorer": explorer, "seed": seed, "particles": particles, "max_steps": max_steps,
              "psi_trust": psi_trust, "psi_trust_chained": psi_trust_chained, "predict_every": predict_every,
              "predictor": predictor or {}, "progress": progress}
             for world in worlds for explorer in explorers for seed in seeds]
    metrics = iter(map_cells(explore_episode, cells, progress="compare explorers"))
    results = {}
    rows = []
    for world in worlds:
        per = {explorer: [next(metrics) for _ in seeds] for explorer in explorers}
        results[world] = per
        kinds = ("combined", "correct", "observed")
        travel_keys = [f"travel_to_{lv}_{kind}_m" for lv in ("85", "90") for kind in kinds]
        keys = travel_keys + ["final_coverage", "final_coverage_correct", "ate_m", "first_prediction_hit_rate",
                              "hypothesis_hit_rate"]
        s = {k: summarize(v, keys) for k, v in per.items()}
        for level in ("85", "90"):
            for kind in kinds:
                key = f"travel_to_{level}_{kind}_m"
                f, p = s["frontier"][key], s["prediction-aware"][key]
                saving = None           # only over the same episodes: a level never reached has no travel
                if f["mean"] and p["mean"] is not None and not (f["missing"] or p["missing"]):
                    saving = 1.0 - p["mean"] / f["mean"]
                rows.append((world, f"travel to {level} % ({kind})", _fmt(f), _fmt(p),
                             f"{saving:+.1%}" if saving is not None else
                             "n/a (not every episode got there)" if f["missing"] or p["missing"] else "n/a"))
        for key, label, d in (("final_coverage", "final coverage (combined)", 3),
                              ("final_coverage_correct", "final coverage (correct)", 3), ("ate_m", "ATE (m)", 3),
                              ("first_prediction_hit_rate", "first-prediction hit rate", 3),
                              ("hypothesis_hit_rate", "hypothesis hit rate", 3)):
            rows.append((world, label, _fmt(s["frontier"][key], d), _fmt(s["prediction-aware"][key], d), ""))
    md = ["| world | metric | frontier | prediction-aware | saving |", "|---|---|---|---|---|"]
    md += [f"| {' | '.join(r)} |" for r in rows]
    return md, results


def _map_iou(base) -> float:
    """Occupied-cell IoU (1-cell tolerance) of the agent's observed map vs the true walls,
    over the cells it observed."""
    from pslam.eval.metrics import map_scores

    observed, _, spec = base.agent.combined()
    region = observed >= 0
    return map_scores(observed == 1, spec, base.truth == 1, spec, tolerance_cells=1, region=region).iou


def filter_run(cell: dict) -> dict:
    """One scripted drive of ``compare filters`` from its plain-data description (``world``,
    ``particles``, ``filter``: ``rbpf`` (S2 weight 0) or ``pslam``, ``seed``, ``max_steps``,
    ``progress``, optional ``proposal``: ``improved`` (default) or ``motion``): ATE, map IoU
    (unrounded), steps and hypotheses."""
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)
    from pslam.eval.episodes import run_exploration

    if cell["filter"] not in FILTERS:
        raise ValueError(f"filter must be one of {', '.join(FILTERS)}, got {cell['filter']!r}")
    env_id, kwargs = explore_env_for(cell["world"])
    config = {"particles": cell["particles"], "s2_weight": FILTERS[cell["filter"]], "coverage_goal": 1.0,
              "proposal": cell.get("proposal", "improved")}
    env = gym.make(env_id, config=config, max_episode_steps=cell["max_steps"], **kwargs)
    try:
        res = run_exploration(env, "route", seed=cell["seed"], max_steps=cell["max_steps"],
                              progress=bool(cell.get("progress")), route=None)   # tour, else the first route
        m = res.metrics()
        iou = _map_iou(env.unwrapped)
    finally:
        env.close()
    return {"world": cell["world"], "particles": cell["particles"], "filter": cell["filter"], "seed": cell["seed"],
            "proposal": config["proposal"], "ate_m": m["ate_m"], "map_iou": float(iou), "steps": m["steps"],
            "hypotheses": m["hypotheses"]}


#: The filters ``compare filters`` sets against each other: name → S2 weight.
FILTERS = {"rbpf": 0.0, "pslam": 1.0}


def compare_filters(worlds, seeds, particles=(5, 10, 30), max_steps: int = 1500,
                    executor=None, proposal: str = "improved") -> tuple[list[str], list]:
    """P-SLAM vs plain RBPF along each world's tour at each particle count; ``(markdown table
    lines, per-run results)``. ``executor``: as in :func:`compare_explorers`. ``proposal``: the
    RBPF's, ``improved`` (scan matching, GMapping) or ``motion`` (the odometry motion model alone,
    FastSLAM 1 as in the paper's RBPF)."""
    map_cells, progress = _cells_map(executor)
    cells = [{"world": world, "particles": n, "filter": name, "seed": seed, "max_steps": max_steps,
              "progress": progress, "proposal": proposal}
             for world in worlds for n in particles for name in FILTERS for seed in seeds]
    runs = map_cells(filter_run, cells, progress="compare filters")
    results = [{**r, "map_iou": round(r["map_iou"], 4)} for r in runs]
    rows = []
    runs = iter(runs)
    for world in worlds:
        for n in particles:
            stats = {}
            for name in FILTERS:
                rs = [next(runs) for _ in seeds]
                ates, ious = [r["ate_m"] for r in rs], [r["map_iou"] for r in rs]
                stats[name] = (np.mean(ates), np.std(ates), np.mean(ious), np.std(ious))
            r, p = stats["rbpf"], stats["pslam"]
            rows.append((world, str(n), f"{r[0]:.3f} ± {r[1]:.3f}", f"{p[0]:.3f} ± {p[1]:.3f}",
                         f"{r[2]:.3f} ± {r[3]:.3f}", f"{p[2]:.3f} ± {p[3]:.3f}"))
    md = ["| world | particles | ATE RBPF (m) | ATE P-SLAM (m) | map IoU RBPF | map IoU P-SLAM |",
          "|---|---|---|---|---|---|"] + [f"| {' | '.join(r)} |" for r in rows]
    return md, results
