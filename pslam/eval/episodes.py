"""Exploration episodes with the baseline explorers, and their metrics.

:func:`run_exploration` drives a ``PSlam/*-Explore-v0`` environment with a frontier explorer
that plans on the P-SLAM agent's own map from its *estimated* pose (plain nearest-frontier, or
prediction-aware: frontiers whose unknown side a trusted hypothesis already predicts are
skipped, and once no other frontier is left the edges of the trusted predicted-free space onto
unknown space are visited, with given-up goals retried before it stops; see
:mod:`pslam.agent.navigation.exploration`) — or with ``explorer="route"``, a scripted drive
along one of the world's named routes (true pose, as the paper's Pioneer was driven from A to C)
— and records per step what the metrics need. Travel is the true path length (m).

The episode metrics carry the environment's ``first_prediction_hit_rate`` (of the cells predicted
before they were first observed, the share whose first predicted state matched the state first
observed; see :class:`~pslam.tasks.explore_env.PSlamExploreEnv`) — not the "cell hit rate" of
:mod:`pslam.eval.hitrate`, which scores the prediction standing at first observation against the
final map.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from pslam.agent.navigation.exploration import ExplorerConfig, FrontierExplorer, trusted_prediction_mask
from pslam.agent.navigation.planning import PathFollower, PlannerConfig
from pslam.eval.metrics import ate
from pslam.eval.routes import choose_route, drive_route, route_follower

EXPLORERS = ("frontier", "prediction-aware", "route")


@dataclass
class EpisodeResult:
    """One episode. Arrays are per step (index 0 = after reset)."""

    explorer: str
    seed: int
    steps: int
    travel: np.ndarray            # cumulative true travel (m)
    coverage: np.ndarray          # combined map (observed ∪ predicted) share of the reachable floor
    coverage_observed: np.ndarray # observed share of the reachable floor
    coverage_correct: np.ndarray  # share of the reachable floor the combined map has right (privileged)
    pose_error: np.ndarray        # |estimate − truth| (m)
    rewards: np.ndarray
    final_info: dict
    seconds: float
    finished: bool
    trajectory_true: np.ndarray = field(repr=False, default=None)
    trajectory_est: np.ndarray = field(repr=False, default=None)
    trajectory_odom: np.ndarray = field(repr=False, default=None)
    frames: list = field(repr=False, default_factory=list)
    collisions: int = 0           # sim steps with wall contact

    def first_reaching(self, series: np.ndarray, level: float) -> tuple[int | None, float | None]:
        """(step, travel in m) at which ``series`` first reaches ``level``; (None, None) if never."""
        idx = np.flatnonzero(series >= level)
        if not idx.size:
            return None, None
        i = int(idx[0])
        return i, float(self.travel[i])

    def metrics(self) -> dict:
        """Summary numbers (JSON-ready)."""
        out = {"explorer": self.explorer, "seed": self.seed, "steps": self.steps,
               "travel_m": round(float(self.travel[-1]), 2), "finished": self.finished,
               "final_coverage": round(float(self.coverage[-1]), 4),
               "final_coverage_observed": round(float(self.coverage_observed[-1]), 4),
               "final_coverage_correct": round(float(self.coverage_correct[-1]), 4),
               "ate_m": round(ate(self.trajectory_est, self.trajectory_true), 4),
               "total_reward": round(float(self.rewards.sum()), 2), "collisions": int(self.collisions),
               "seconds": round(self.seconds, 1)}
        for level in (0.85, 0.90):
            for name, series in (("combined", self.coverage), ("observed", self.coverage_observed),
                                 ("correct", self.coverage_correct)):
                step, travel = self.first_reaching(series, level)
                out[f"steps_to_{int(level * 100)}_{name}"] = step
                out[f"travel_to_{int(level * 100)}_{name}_m"] = None if travel is None else round(travel, 2)
        fi = self.final_info
        for k in ("first_prediction_hit_rate", "cells_scored", "hypothesis_hit_rate", "explored_area_m2",
                  "predicted_area_m2"):
            v = fi.get(k)
            out[k] = None if v is None else (round(float(v), 4) if isinstance(v, float) else v)
        out["hypotheses"] = fi.get("hypotheses")
        return out


def run_exploration(env, explorer: str = "frontier", seed: int = 0, max_steps: int | None = None,
                    psi_trust: float = 0.8, stop_at: float | None = None, progress: bool = False,
                    frame_every: int = 0, explorer_config: ExplorerConfig | None = None,
                    route: str | None = None, psi_trust_chained: float | None = None) -> EpisodeResult:
    """Run one episode of ``env`` (a ``PSlamExploreEnv``, possibly wrapped) with ``explorer``.

    ``stop_at``: end when the observed coverage reaches it (default: run until the env ends or
    the explorer runs out of frontiers). ``frame_every``: keep a rendered frame every k steps.
    ``route``: the route name for ``explorer="route"`` (default: ``tour``, else the first route).
    ``psi_trust`` / ``psi_trust_chained``: which hypotheses the prediction-aware explorer trusts
    (:func:`~pslam.agent.navigation.exploration.trusted_prediction_mask`).
    """
    if explorer not in EXPLORERS:
        raise ValueError(f"explorer must be one of {EXPLORERS}, got {explorer!r}")
    base = env.unwrapped
    limit = max_steps or (env.spec.max_episode_steps if env.spec and env.spec.max_episode_steps else 3000)
    obs, info = env.reset(seed=seed)
    if explorer == "route":
        _, waypoints = choose_route(base.sim.world, route)
        driver = route_follower(base.sim, waypoints)
        steps = drive_route(env, driver, obs, info, limit, step_stop_action=False)
    else:
        rp = base.sim.robot_params
        aware = explorer == "prediction-aware"
        if explorer_config is None:             # plan and follow with the simulated robot's own limits
            explorer_config = ExplorerConfig(planner=PlannerConfig(robot_radius=rp.radius), retry_given_up=aware)
        driver = FrontierExplorer(explorer_config, PathFollower(max_speed=rp.max_speed, max_yaw_rate=rp.max_yaw_rate,
                                                                max_accel=rp.max_accel,
                                                                period=base.sim.control_period))
        steps = _explore(env, driver, info, limit, aware, psi_trust, psi_trust_chained)
    return record_episode(env, steps, info, explorer, seed, limit, progress=progress, frame_every=frame_every,
                          stop_at=stop_at, done=lambda: bool(driver.done if explorer == "route" else driver.finished))


def record_episode(env, steps, info, name: str, seed: int, limit: int, *, progress: bool = False,
                   frame_every: int = 0, stop_at: float | None = None, done=lambda: False) -> EpisodeResult:
    """Consume ``steps`` (an iterator of the explore env's ``(obs, reward, terminated, truncated,
    info)`` after a reset that returned ``info``) and record what :class:`EpisodeResult` holds.

    ``env``: the explore env (possibly wrapped). ``done()``: whether the driver finished on its own
    when ``steps`` runs out (the episode's ``finished`` flag). ``stop_at``: end when the observed
    coverage reaches it.
    """
    base = env.unwrapped
    cov_ok = [info["coverage_correct"]]
    travel, cov, cov_obs, err, rew = [0.0], [info["coverage"]], [info["coverage_observed"]], \
        [info["pose_error_m"]], [0.0]
    true_xy, est_xy = [info["pose"].copy()], [info["pose_estimate"].copy()]
    odom_xy = [base.agent.odometry_pose]
    frames = []
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=limit, desc=f"{base.sim.world.name} {name} seed {seed}", unit="step", leave=False,
                   mininterval=1.0)
    collisions = 0
    finished = False
    for step, (_, r, terminated, truncated, info) in enumerate(steps, 1):
        collisions += int(bool(info.get("collision", False)))
        travel.append(travel[-1] + float(np.hypot(*(info["pose"][:2] - true_xy[-1][:2]))))
        cov.append(info["coverage"])
        cov_obs.append(info["coverage_observed"])
        cov_ok.append(info["coverage_correct"])
        err.append(info["pose_error_m"])
        rew.append(r)
        true_xy.append(info["pose"].copy())
        est_xy.append(info["pose_estimate"].copy())
        odom_xy.append(base.agent.odometry_pose)
        if frame_every and step % frame_every == 0 and base.render_mode == "rgb_array":
            frames.append(env.render())
        if bar is not None:
            bar.update(1)
            if step % 50 == 0:
                bar.set_postfix(cov=f"{info['coverage']:.2f}", err=f"{info['pose_error_m']:.2f}")
        if terminated or truncated or (stop_at is not None and info["coverage_observed"] >= stop_at):
            finished = bool(terminated)
            break
    else:                                   # the route was driven or the frontiers ran out (or the step limit)
        finished = bool(done())
    if bar is not None:
        bar.close()
    return EpisodeResult(name, seed, len(travel) - 1, np.array(travel), np.array(cov), np.array(cov_obs),
                         np.array(cov_ok),
                         np.array(err), np.array(rew), info, time.perf_counter() - t0, finished,
                         np.array(true_xy), np.array(est_xy), np.array(odom_xy), frames, collisions)


def _explore(env, explorer: FrontierExplorer, info, limit: int, aware: bool, psi_trust: float,
             psi_trust_chained: float | None):
    """Step ``env`` with ``explorer`` (planning on the agent's map from its estimated pose; ``aware``:
    skipping frontiers that trusted predictions cover, with the trusted predicted-free cells given
    as ``predicted_free`` for the frontiers behind predictions) and yield each step's ``(obs, reward,
    terminated, truncated, info)``, at most ``limit``; ends before stepping when the explorer runs
    out of frontiers (``explorer.finished``)."""
    agent = env.unwrapped.agent
    for _ in range(limit):
        observed, predicted, spec = agent.combined()
        mask = free = None
        if aware and agent.predictor is not None:
            mask = trusted_prediction_mask(agent.predictor.layer, observed, psi_trust, psi_trust_chained)
            free = mask & (predicted == 0)          # frontiers behind trusted predictions count too
        action = explorer(observed, spec, info["pose_estimate"], mask, free)
        if explorer.finished:
            return
        obs, reward, terminated, truncated, info = env.step(action)
        yield obs, reward, terminated, truncated, info


def summarize(results: list[EpisodeResult] | list[dict], keys=("travel_to_85_observed_m", "travel_to_90_observed_m",
                                                   "steps_to_85_observed", "travel_to_85_combined_m",
                                                   "final_coverage", "ate_m", "first_prediction_hit_rate",
                                                   "hypothesis_hit_rate")) -> dict:
    """Mean ± std over episodes (:class:`EpisodeResult` objects or their :meth:`~EpisodeResult.metrics`)
    for each of ``keys`` (episodes that never reached a level are left out of that mean and counted
    in ``<key>_missing``)."""
    out = {}
    ms = [r if isinstance(r, dict) else r.metrics() for r in results]
    for k in keys:
        vals = [m[k] for m in ms if m.get(k) is not None and not (isinstance(m[k], float) and math.isnan(m[k]))]
        out[k] = {"mean": float(np.mean(vals)) if vals else None, "std": float(np.std(vals)) if vals else None,
                  "n": len(vals), "missing": len(ms) - len(vals)}
    return out
