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
"""
from __future__ import annotations

import numpy as np


def explore_env_for(world: str) -> tuple[str, dict]:
    """``(env id, gym.make kwargs)`` of the exploration env of ``world`` (``"random"``: a
    generated office per seed; else a built-in name, world file or ROS map YAML)."""
    if world == "random":
        return "PSlam/RandomOffice-Explore-v0", {}
    return "PSlam/Office-Explore-v0", {"world": world}


def _fmt(stat: dict, digits: int = 1) -> str:
    if stat["mean"] is None:
        return "n/a"
    s = f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"
    return s + (f" ({stat['missing']} never)" if stat["missing"] else "")


def compare_explorers(worlds, seeds, *, particles: int = 30, max_steps: int = 4000, psi_trust: float = 0.8,
                      psi_trust_chained: float | None = None, predict_every: int | None = None,
                      predictor: dict | None = None) -> tuple[list[str], dict]:
    """Run both explorers on every world × seed; ``(markdown table lines, per-episode metrics by
    world and explorer)``."""
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)
    from pslam.eval.episodes import run_exploration, summarize

    results = {}
    rows = []
    for world in worlds:
        env_id, kwargs = explore_env_for(world)
        per = {}
        for explorer in ("frontier", "prediction-aware"):
            eps = []
            for seed in seeds:
                config = {"particles": particles, "coverage_goal": 1.0}
                if predict_every:
                    config["predict_every"] = predict_every
                if predictor:
                    config["predictor"] = predictor
                env = gym.make(env_id, config=config, max_episode_steps=max_steps, **kwargs)
                eps.append(run_exploration(env, explorer, seed=seed, psi_trust=psi_trust, progress=True,
                                           psi_trust_chained=psi_trust_chained))
                env.close()
            per[explorer] = eps
        results[world] = {k: [r.metrics() for r in v] for k, v in per.items()}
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


def compare_filters(worlds, seeds, particles=(5, 10, 30), max_steps: int = 1500) -> tuple[list[str], list]:
    """P-SLAM vs plain RBPF along each world's tour at each particle count; ``(markdown table
    lines, per-run results)``."""
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)
    from pslam.eval.episodes import run_exploration

    rows, results = [], []
    for world in worlds:
        env_id, kwargs = explore_env_for(world)
        for n in particles:
            stats = {}
            for name, weight in (("rbpf", 0.0), ("pslam", 1.0)):
                ates, ious = [], []
                for seed in seeds:
                    env = gym.make(env_id, config={"particles": n, "s2_weight": weight, "coverage_goal": 1.0},
                                   max_episode_steps=max_steps, **kwargs)
                    res = run_exploration(env, "route", seed=seed, max_steps=max_steps, progress=True,
                                          route=None)   # tour, else the first route
                    m = res.metrics()
                    iou = _map_iou(env.unwrapped)
                    results.append({"world": world, "particles": n, "filter": name, "seed": seed,
                                    "ate_m": m["ate_m"], "map_iou": round(iou, 4), "steps": m["steps"],
                                    "hypotheses": m["hypotheses"]})
                    ates.append(m["ate_m"])
                    ious.append(iou)
                    env.close()
                stats[name] = (np.mean(ates), np.std(ates), np.mean(ious), np.std(ious))
            r, p = stats["rbpf"], stats["pslam"]
            rows.append((world, str(n), f"{r[0]:.3f} ± {r[1]:.3f}", f"{p[0]:.3f} ± {p[1]:.3f}",
                         f"{r[2]:.3f} ± {r[3]:.3f}", f"{p[2]:.3f} ± {p[3]:.3f}"))
    md = ["| world | particles | ATE RBPF (m) | ATE P-SLAM (m) | map IoU RBPF | map IoU P-SLAM |",
          "|---|---|---|---|---|---|"] + [f"| {' | '.join(r)} |" for r in rows]
    return md, results
