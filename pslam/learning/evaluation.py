"""Evaluating exploration policies (``pslam evaluate``): a trained goal-selection policy, the
nearest-frontier and the prediction-aware explorers on the same worlds and seeds, with the real
P-SLAM agent (RBPF) in the loop.

Every episode is recorded per *simulator* step by :func:`pslam.eval.episodes.record_episode`, so
the policy's numbers (travel and steps to 85 % / 90 % combined and correct coverage, final
coverage, collisions, ATE, hit rates) are measured exactly as the explorers' are. Worlds:
``gen:A-B`` (generated offices by generator seed; training uses seeds >= 1000), built-in names,
world files and ROS map YAMLs.
"""
from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

#: Explorers :func:`evaluate` knows: a policy file, the two frontier explorers, and ``goal-0``
#: (the goal env always taking candidate 0, which is the nearest-frontier goal: a check that the
#: goal env's driving matches the explorer's).
BASELINES = ("frontier", "prediction-aware", "goal-0")
#: The packaged policy (``pslam evaluate`` without a policy argument).
SHIPPED_POLICY = "goal_policy.zip"


def shipped_policy_path():
    """Path of the policy shipped as package data (``pslam/learning/policies/``), or None."""
    from importlib import resources

    p = resources.files("pslam.learning") / "policies" / SHIPPED_POLICY
    return p if p.is_file() else None


@dataclass(frozen=True)
class EvalSettings:
    """``particles``: RBPF particles in the loop. ``max_sim_steps``: simulator steps per episode.
    ``explore``: further explore-env config (``slam`` stays ``rbpf`` unless set here)."""

    particles: int = 30
    max_sim_steps: int = 4000
    explore: dict = field(default_factory=dict)

    def explore_config(self) -> dict:
        # run until the explorer has nothing left (coverage levels are read off the recorded series)
        return {"particles": self.particles, "coverage_goal": 1.0, **self.explore}


def world_arg(source: str):
    """The ``world=`` argument for a source: a generated office for ``gen:N``, else the name/path
    (:func:`pslam.eval.sources.world_of`)."""
    from pslam.eval.sources import world_of

    return world_of(source)


def _policy_steps(goal_env, model, obs, deterministic: bool = True):
    """Yield the explore env's sim steps while ``model`` picks goals in ``goal_env`` (just reset,
    ``obs`` its observation), until the goal env's episode ends or no goal is left."""
    base = goal_env.unwrapped
    inner = base.explore
    buffer: list = []
    original = inner.step

    def recording_step(action):
        out = original(action)
        buffer.append(out)
        return out

    inner.step = recording_step
    try:
        while True:
            masks = base.action_masks()
            if not masks.any():
                return
            if model is None:                         # goal-0: the nearest-frontier goal every time
                action = 0
            else:
                action, _ = model.predict(obs, action_masks=masks, deterministic=deterministic)
            obs, _, terminated, truncated, _ = goal_env.step(int(action))
            yield from buffer
            buffer.clear()
            if terminated or truncated:
                return
    finally:
        del inner.step                                # back to the class's method


def policy_episode(goal_env, model, seed: int, progress: bool = False, name: str = "policy"):
    """One recorded episode of ``model`` (a MaskablePPO, or None for ``goal-0``) in ``goal_env``."""
    from pslam.eval.episodes import record_episode

    base = goal_env.unwrapped
    obs, info = goal_env.reset(seed=seed)
    steps = _policy_steps(goal_env, model, obs)
    try:
        return record_episode(base.explore, steps, info, name, seed, int(base.config["max_sim_steps"]),
                              progress=progress, done=lambda: len(base.candidates) == 0)
    finally:
        steps.close()


@functools.lru_cache(maxsize=2)
def load_policy(path: str):
    """The MaskablePPO at ``path``, loaded once per process (every policy episode would otherwise
    read and unpickle it again); ``predict`` does not change it."""
    from sb3_contrib import MaskablePPO

    return MaskablePPO.load(path, device="cpu")


def episode_metrics(cell: dict) -> dict:
    """The metrics of one evaluation episode from its plain-data description (one cell of
    :func:`evaluate` or of an ``evaluate`` sweep): ``policy`` (path of the MaskablePPO, for
    ``explorer="policy"``), ``world`` (a source), ``seed``, ``explorer`` (``policy`` or one of
    :data:`BASELINES`), ``particles``, ``max_steps``, ``env`` (further explore-env config),
    ``progress`` (a step bar)."""
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)
    from pslam.eval.episodes import run_exploration

    settings = EvalSettings(particles=cell["particles"], max_sim_steps=cell["max_steps"],
                            explore=dict(cell.get("env") or {}))
    name, seed, progress = cell["explorer"], cell["seed"], bool(cell.get("progress"))
    world = world_arg(cell["world"])
    if name in ("policy", "goal-0"):
        model = load_policy(str(cell["policy"])) if name == "policy" else None
        env = gym.make("PSlam/Office-ExploreGoal-v0", world=world,
                       config={"explore": settings.explore_config(), "max_sim_steps": settings.max_sim_steps},
                       max_episode_steps=settings.max_sim_steps)
        try:
            res = policy_episode(env, model, seed, progress, name)
        finally:
            env.close()
    else:
        env = gym.make("PSlam/Office-Explore-v0", world=world, config=settings.explore_config(),
                       max_episode_steps=settings.max_sim_steps)
        try:
            res = run_exploration(env, name, seed=seed, max_steps=settings.max_sim_steps, progress=progress)
        finally:
            env.close()
    return res.metrics()


def evaluate(policy_path, sources: list[str], seeds: list[int], settings: EvalSettings | None = None,
             explorers=BASELINES[:2], progress: bool = True, executor=None) -> dict:
    """Episodes of the policy at ``policy_path`` (None: none) and of ``explorers`` on every source ×
    seed; ``{source: {explorer: [episode metrics]}}`` plus ``"_meta"`` (settings, seconds).

    ``executor``: where the episodes run (:mod:`pslam.experiments.engine`: local processes, Ray;
    default: one after the other here); every episode is seeded on its own, so the results are
    those of a serial run."""
    settings = settings or EvalSettings()
    unknown = [e for e in explorers if e not in BASELINES]
    if unknown:
        raise ValueError(f"unknown explorer(s) {', '.join(unknown)}; known: {', '.join(BASELINES)}")
    from pslam.eval.sources import generator_seed

    for s in sources:                                                # before any episode runs
        generator_seed(s)
    names = (["policy"] if policy_path is not None else []) + list(explorers)
    parallel = executor is not None and executor.parallel
    cells = [{"policy": None if policy_path is None else str(policy_path), "world": source, "seed": seed,
              "explorer": name, "particles": settings.particles, "max_steps": settings.max_sim_steps,
              "env": dict(settings.explore), "progress": progress and not parallel}
             for source in sources for seed in seeds for name in names]
    t0 = time.perf_counter()
    if executor is None:
        metrics = [episode_metrics(c) for c in cells]
    else:
        order = _longest_first(cells) if parallel else list(range(len(cells)))
        done = executor.map(episode_metrics, [cells[i] for i in order], progress="evaluate" if progress else None)
        metrics = [None] * len(cells)
        for i, m in zip(order, done):
            metrics[i] = m
    out: dict = {}
    for cell, m in zip(cells, metrics):
        out.setdefault(cell["world"], {n: [] for n in names})[cell["explorer"]].append(m)
    out["_meta"] = {"policy": None if policy_path is None else str(policy_path), "sources": sources,
                    "seeds": list(seeds), "particles": settings.particles, "max_sim_steps": settings.max_sim_steps,
                    "explorers": names, "seconds": round(time.perf_counter() - t0, 1),
                    "workers": executor.workers if executor is not None else 1}
    return out


def _longest_first(cells: list[dict]) -> list[int]:
    """Indices of ``cells`` in the order to hand them to parallel workers: the longest episodes
    first (longest-processing-time-first scheduling, within 4/3 of the best makespan), estimated
    by the world's bounding-box area — generated offices by their generator (0.3 s each, once per
    world), any other world (built-in, world file, ROS map: usually the large ones) before them.
    On the 60 episodes of ``pslam evaluate --worlds gen:0-19`` the area ranks the episode times with
    correlation 0.86 and the 2-worker makespan of the recorded times drops 1207 → 1179 s (the
    area-blind order)."""
    from pslam.eval.sources import generator_seed, world_of

    area: dict[str, float] = {}
    for c in cells:
        src = c["world"]
        if src not in area:
            if generator_seed(src) is None:
                area[src] = math.inf
            else:
                x0, y0, x1, y1 = world_of(src).bounds
                area[src] = (x1 - x0) * (y1 - y0)
    return sorted(range(len(cells)), key=lambda i: -area[cells[i]["world"]])


#: Rows of the evaluation table: (metric key, label, digits).
TABLE_ROWS = (("travel_to_85_correct_m", "travel to 85 % correct coverage (m)", 1),
              ("travel_to_90_correct_m", "travel to 90 % correct coverage (m)", 1),
              ("travel_to_85_combined_m", "travel to 85 % combined coverage (m)", 1),
              ("travel_to_90_combined_m", "travel to 90 % combined coverage (m)", 1),
              ("steps_to_85_correct", "steps to 85 % correct coverage", 0),
              ("final_coverage", "final coverage (combined)", 3),
              ("final_coverage_correct", "final coverage (correct)", 3),
              ("collisions", "collision steps", 1),
              ("ate_m", "ATE (m)", 3),
              ("first_prediction_hit_rate", "first-prediction hit rate", 3),
              ("hypothesis_hit_rate", "hypothesis hit rate", 3))


def _stat(values) -> dict:
    vals = [v for v in values if v is not None and not (isinstance(v, float) and np.isnan(v))]
    return {"mean": float(np.mean(vals)) if vals else None, "std": float(np.std(vals)) if vals else None,
            "n": len(vals), "missing": len(values) - len(vals)}


def _fmt(s: dict, digits: int) -> str:
    if s["mean"] is None:
        return "n/a"
    txt = f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f}"
    return txt + (f" ({s['missing']} never)" if s["missing"] else "")


def evaluation_table(results: dict) -> list[str]:
    """Markdown lines: per group of sources (all ``gen:`` sources pooled, each other source alone),
    mean ± std over episodes of :data:`TABLE_ROWS` per explorer, and the policy's saving in travel
    to 85 % correct coverage over each explorer (over the episodes where both got there)."""
    meta = results["_meta"]
    names = meta["explorers"]
    groups: dict[str, list[str]] = {}
    for s in meta["sources"]:
        groups.setdefault("generated offices" if s.startswith("gen:") else s, []).append(s)
    md = ["| worlds | metric | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for label, members in groups.items():
        eps = {n: [m for s in members for m in results[s][n]] for n in names}
        title = f"{label} ({len(members)} × {len(meta['seeds'])} seeds)"
        for key, row, digits in TABLE_ROWS:
            cells = [_fmt(_stat([m.get(key) for m in eps[n]]), digits) for n in names]
            md.append(f"| {title} | {row} | " + " | ".join(cells) + " |")
        if "policy" in names:
            for other in names:
                if other == "policy":
                    continue
                pairs = [(p["travel_to_85_correct_m"], o["travel_to_85_correct_m"])
                         for p, o in zip(eps["policy"], eps[other])
                         if p["travel_to_85_correct_m"] is not None and o["travel_to_85_correct_m"] is not None]
                if pairs:
                    p, o = np.array(pairs, float).T
                    saving = f"{1.0 - p.mean() / o.mean():+.1%} over {len(pairs)} episodes"
                else:
                    saving = "n/a (no episode pair reached 85 %)"
                md.append(f"| {title} | policy's saving vs {other} (travel to 85 % correct) | {saving} |"
                          + " |" * (len(names) - 1))
    return md
