"""Goal-selection environment: one step = the policy picks an exploration goal among candidates, and
the planner + pure pursuit drive there on the agent's own map (Active Neural SLAM's global policy,
MapExRL-style frontier choice)."""
from __future__ import annotations

import copy
import math
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pslam.agent.navigation.candidates import CANDIDATE_FEATURES, CandidateSet, goal_candidates
from pslam.agent.navigation.exploration import ExplorerConfig, trusted_prediction_mask
from pslam.agent.navigation.planning import GridPlanner, PathFollower, PlannerConfig, simplify_path, trail_mask
from pslam.agent.prediction.frontier import frontier_mask
from pslam.sim.options import dataclass_from, merge_config, require_positive
from pslam.tasks.explore_env import STATE_FIELDS, PSlamExploreEnv

#: Documented defaults of the ``config`` argument (see :class:`PSlamGoalEnv`).
GOAL_CONFIG: dict[str, Any] = {
    "explore": {},                # PSlamExploreEnv config (EXPLORE_CONFIG overrides), passed through as is
    "candidates": 8,              # K: candidate slots = actions
    "macro_steps": 10,            # sim-step budget of one goal (one env step); = replan_every: see the docstring
    "replan_every": 10,           # sim steps between re-plans of the path to the goal (as FrontierExplorer)
    "max_sim_steps": 3000,        # truncate once the episode ran this many sim steps (0: no limit)
    "end_when_explored": True,    # end a goal early once its frontier is gone (end_reason "explored")
    "skip_trusted": False,        # candidates from the prediction-aware explorer's frontiers
    "psi_trust": 0.8,             # trusted_prediction_mask thresholds (trusted_share feature, skip_trusted)
    "psi_trust_chained": None,
    "global_size": 64,            # pixels of the global map (square)
    "explorer": {},               # ExplorerConfig field overrides (min_frontier, view_range, give_up_steps, ...)
    "invalid_action": "raise",    # "raise": a masked action is a ValueError; "first": it drives to candidate 0
}

GLOBAL_CHANNELS = ("occupied", "explored", "predicted", "robot")
GOAL_STATE_FIELDS = STATE_FIELDS + ("heading_sin", "heading_cos", "candidates_share", "elapsed_share")
END_REASONS = ("reached", "unreachable", "explored", "budget", "terminated", "truncated", "no_goals")
#: bound of the candidate features' Box (every feature is clipped to ±this)
FEATURE_BOUND = 1000.0


class PSlamGoalEnv(gym.Env):
    """Goal selection for exploration: the policy picks one of K candidate goals, a planner drives there.

    ## Description
    Wraps a :class:`~pslam.tasks.explore_env.PSlamExploreEnv` (built inside with
    ``config["explore"]``; its P-SLAM agent, rewards and coverage goal unchanged). After every reset
    and step, :func:`~pslam.agent.navigation.candidates.goal_candidates` lists up to K goals on the
    agent's own map (the coarse observed map of :meth:`PSlamAgent.combined`), from its *estimated*
    pose: one per frontier cluster, plus viewpoints for frontiers it cannot reach, sorted by travel
    cost — **candidate 0 is the nearest-frontier explorer's goal** (``skip_trusted``: the
    prediction-aware explorer's). A step drives to the chosen goal as
    :func:`~pslam.eval.episodes.run_exploration` drives the frontier explorer: the
    :class:`~pslam.agent.navigation.planning.GridPlanner` path, simplified, followed by pure pursuit
    (:class:`~pslam.agent.navigation.planning.PathFollower` with the robot's limits) from the estimated
    pose, the path re-planned to the same goal on the updated map every ``replan_every`` sim steps,
    until the goal is reached, becomes unreachable, its frontier is gone (``end_when_explored``), the
    ``macro_steps`` budget runs out or the underlying env ends. With ``macro_steps`` equal to
    ``replan_every`` (the default, 10 sim steps = 1 s) the policy decides as often as the frontier
    explorer re-decides, and choosing candidate 0 at every step reproduces the nearest-frontier
    explorer's episode step for step (measured: identical travel, steps and coverage on the
    L-corridor in oracle mode); a longer budget commits to a goal for longer, which is cheaper to
    train but costs travel (candidate 0 with a 50-step budget: 37.4 m instead of 32.1 m on the
    office). Goals tried for more than
    ``give_up_steps`` sim steps over consecutive steps without being reached are blacklisted, and a
    viewpoint is used once, as in :class:`~pslam.agent.navigation.exploration.FrontierExplorer`.

    ## Action Space
    ``Discrete(K)``: the candidate slot. Only slots holding a candidate are valid:
    :meth:`action_masks` (sb3-contrib ``MaskablePPO``'s convention, True = valid) and
    ``obs["mask"]`` say which. A masked action raises ``ValueError``: driving to a goal that does not
    exist has no meaning, and silently replacing it (by candidate 0, or by a no-op step) would
    credit the policy for an action it did not take and hide a missing mask in the training loop;
    ``config["invalid_action"] = "first"`` opts in to that replacement (by candidate 0, flagged in
    ``info["invalid_action"]``) for algorithms without masking. When no candidate is left at all
    every action is masked; any action then ends the episode at once (``"no_goals"``, no sim step).

    ## Observation Space
    ``Dict``:

    * ``map`` — (4, S, S) uint8: the explore env's egocentric crop after the last sim step
      (channels :data:`~pslam.tasks.explore_env.MAP_CHANNELS`, heading up);
    * ``global_map`` — (4, G, G) uint8 (G = ``global_size``): the agent's whole map, north up,
      padded to a square (centred) and area-downsampled, as Active Neural SLAM's global map:
      ``occupied`` (255 where any observed-occupied cell falls in the pixel), ``explored`` (share of
      observed cells × 255), ``predicted`` (share of unknown cells with a live prediction × 255),
      ``robot`` (the estimated trajectory's pixels 128, the current pixel and its 8 neighbours 255);
    * ``candidates`` — (K·F,) float32, ``.reshape(K, F)`` for one row per slot (flat because SB3's
      checker and ``MultiInputPolicy`` take only 1-D vectors and images): per slot the features of
      :data:`~pslam.agent.navigation.candidates.CANDIDATE_FEATURES` (units in
      :mod:`pslam.agent.navigation.candidates`; metres, shares, sin/cos), clipped to
      ±:data:`FEATURE_BOUND`, zero rows for empty slots;
    * ``mask`` — (K,) int8: 1 for valid slots (= :meth:`action_masks`);
    * ``state`` — (9,) float32: the explore env's state after the last sim step (speed m/s, yaw rate
      rad/s, gyro rad/s, explored share, predicted share), sin and cos of the estimated heading
      (relates the north-up global map to the heading-relative bearings), valid candidates / K, and
      the episode's sim steps / ``max_sim_steps`` (0 without a limit).

    ## Rewards
    The sum of the explore env's rewards over the step's sim steps (see
    :class:`~pslam.tasks.explore_env.PSlamExploreEnv`: new correct area − wrong area − collisions −
    ``time_penalty`` per sim step, so longer drives cost more time); 0 for a step without sim steps.

    ## Episode End
    Terminated when the explore env terminates (combined coverage ≥ ``coverage_goal`` of
    ``config["explore"]``), or when no candidate is left after a step (``end_reason`` ``"no_goals"``);
    truncated when the explore env truncates, after ``max_sim_steps`` sim steps, or by the registered
    ``max_episode_steps`` (goal steps).

    ## Info
    The explore env's info after the step's last sim step (after reset: the reset's), plus
    ``sim_steps`` (sim steps of this step), ``total_sim_steps``, ``travel_m`` (true path length of this
    step, privileged), ``end_reason`` (:data:`END_REASONS`), why the step ended: ``"reached"`` (the
    follower reached the goal), ``"unreachable"`` (a re-plan found no path to it, nor to a cell within
    ``blacklist_radius``), ``"explored"`` (no frontier cell left within ``blacklist_radius`` of the
    cell the goal serves), ``"budget"`` (``macro_steps`` ran out), ``"terminated"`` / ``"truncated"``
    (the explore env or ``max_sim_steps`` ended the episode), and ``"no_goals"`` when the episode
    ends for want of candidates (this overrides the others);
    ``candidate`` (the chosen candidate's features by name), ``candidate_index``, ``goal_xy`` (world
    m), ``viewpoint``, ``invalid_action``, ``candidates`` (how many candidates the new observation holds).

    ## Arguments
    ``world``: as :class:`~pslam.sim.slam_env.PSlamEnv` (a built-in name, a world or ROS-map YAML,
    a :class:`~pslam.sim.world.world.World`, ``"random"``); ``config``: overrides of
    :data:`GOAL_CONFIG` (``explore``: the explore env's config); ``render_mode``: ``"rgb_array"`` or None
    (the explore env's frame).

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, world="office", config: dict | None = None, render_mode: str | None = None):
        super().__init__()
        self.config = config = merge_config(GOAL_CONFIG, config)
        require_positive(config, ("candidates", "macro_steps", "replan_every"))
        require_positive(config, ("max_sim_steps",), allow_zero=True)
        if int(config["global_size"]) < 36:
            raise ValueError("config.global_size: must be >= 36 pixels (SB3's CNN needs 36x36)")
        if config["invalid_action"] not in ("raise", "first"):
            raise ValueError(f"config.invalid_action: expected 'raise' or 'first', got {config['invalid_action']!r}")
        self.render_mode = render_mode
        self.explore = PSlamExploreEnv(world, config=config["explore"], render_mode=render_mode)
        rp = self.explore.sim.robot_params
        if "planner" in config["explorer"]:
            raise ValueError("config.explorer.planner: set by the env (from the robot's radius), not an option")
        explorer = {**config["explorer"], "replan_every": config["replan_every"],
                    "planner": PlannerConfig(robot_radius=rp.radius)}
        self.explorer_config = dataclass_from(ExplorerConfig, explorer, "explorer")
        self.follower = PathFollower(max_speed=rp.max_speed, max_yaw_rate=rp.max_yaw_rate, max_accel=rp.max_accel,
                                     period=self.explore.sim.control_period)
        K, G = int(config["candidates"]), int(config["global_size"])
        crop = self.explore.observation_space["map"]
        self.action_space = spaces.Discrete(K)
        self.observation_space = spaces.Dict({
            "map": crop,
            "global_map": spaces.Box(0, 255, (len(GLOBAL_CHANNELS), G, G), np.uint8),
            "candidates": spaces.Box(-FEATURE_BOUND, FEATURE_BOUND, (K * len(CANDIDATE_FEATURES),), np.float32),
            "mask": spaces.Box(0, 1, (K,), np.int8),
            "state": spaces.Box(-50.0, 50.0, (len(GOAL_STATE_FIELDS),), np.float32),
        })
        self.candidates: CandidateSet = CandidateSet([])

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # the explore env is seeded with the same seed: episode s here starts as run_exploration(seed=s)
        obs, info = self.explore.reset(seed=seed, options=options)
        self._inner_obs, self._inner_info = obs, info
        self.follower.reset()
        self._total = 0
        self._blacklist: list[np.ndarray] = []
        self._looked: list[np.ndarray] = []
        self._last_goal: np.ndarray | None = None
        self._goal_steps = 0
        self._visited = np.zeros((int(self.config["global_size"]),) * 2, bool)
        self._trail: list[np.ndarray] = []          # estimated positions (the explorer's squeeze fallback)
        self._mark_visited()
        self._update_candidates()
        return self._observation(), {**copy.deepcopy(info), "candidates": len(self.candidates), "total_sim_steps": 0}

    def action_masks(self) -> np.ndarray:
        """(K,) bool: True for the slots holding a candidate (sb3-contrib MaskablePPO convention)."""
        return self.candidates.mask(self.action_space.n)

    def step(self, action):
        K = int(self.action_space.n)
        try:
            a = int(np.asarray(action).reshape(-1)[0]) if np.ndim(action) else int(action)
        except (TypeError, ValueError, IndexError):
            raise ValueError(f"action: expected a candidate index in [0, {K}), got {action!r}") from None
        if not 0 <= a < K:
            raise ValueError(f"action: expected a candidate index in [0, {K}), got {a}")
        n = len(self.candidates)
        extra = {"sim_steps": 0, "travel_m": 0.0, "candidate": None, "candidate_index": None, "goal_xy": None,
                 "viewpoint": None, "invalid_action": False}
        if n == 0:                         # every slot masked: nothing left to explore
            info = {**copy.deepcopy(self._inner_info), **extra, "end_reason": "no_goals", "candidates": 0,
                    "total_sim_steps": self._total}
            return self._observation(), 0.0, True, False, info
        invalid = a >= n
        if invalid:
            if self.config["invalid_action"] == "raise":
                raise ValueError(f"action {a} is masked: only {n} of {K} candidate slots hold a goal "
                                 f"(valid: 0..{n - 1}; see action_masks() or obs['mask'])")
            a = 0
        cand = self.candidates[a]
        reward, steps, travel, reason, terminated, truncated = self._drive(cand)
        # bookkeeping as FrontierExplorer: a viewpoint is used once; a goal tried too long is given up
        if cand.viewpoint and reason == "reached":
            self._looked.append(cand.goal_xy)
        c = self.explorer_config
        same = self._last_goal is not None and np.hypot(*(cand.goal_xy - self._last_goal)) <= c.blacklist_radius
        self._goal_steps = (self._goal_steps if same else 0) + steps
        self._last_goal = cand.goal_xy
        if reason == "reached":
            self._goal_steps = 0
        elif self._goal_steps > c.give_up_steps:
            (self._looked if cand.viewpoint else self._blacklist).append(cand.goal_xy)
            self._goal_steps, self._last_goal = 0, None
        self._update_candidates()
        if not (terminated or truncated) and len(self.candidates) == 0:
            terminated, reason = True, "no_goals"
        extra.update(sim_steps=steps, travel_m=travel, candidate=cand.feature_dict(), candidate_index=a,
                     goal_xy=cand.goal_xy.copy(), viewpoint=cand.viewpoint, invalid_action=invalid)
        info = {**copy.deepcopy(self._inner_info), **extra, "end_reason": reason, "candidates": len(self.candidates),
                "total_sim_steps": self._total}
        return self._observation(), float(reward), bool(terminated), bool(truncated), info

    # ------------------------------------------------------------------ driving
    def _drive(self, cand):
        """Drive to ``cand`` for at most ``macro_steps`` sim steps; (reward sum, sim steps, true travel,
        end reason, terminated, truncated)."""
        config, env, follower = self.config, self.explore, self.follower
        follower.set_path(simplify_path(self.candidates.planner.path_to_cell(cand.goal_rc)))
        reward, steps, travel = 0.0, 0, 0.0
        terminated = truncated = False
        reason = "budget"
        limit = int(config["max_sim_steps"])
        for t in range(int(config["macro_steps"])):
            if t > 0 and t % int(config["replan_every"]) == 0:
                observed, spec = self._planning_map()
                if config["end_when_explored"] and not self._frontier_left(cand.target_rc, observed, spec):
                    reason = "explored"
                    break
                path = self._replan(observed, spec, cand.goal_rc)
                if path is None:
                    reason = "unreachable"
                    break
                follower.set_path(simplify_path(path))
            action = follower(self._inner_info["pose_estimate"])
            if follower.done:
                reason = "reached"
                break
            prev = self._inner_info["pose"]
            obs, r, terminated, truncated, info = env.step(action)
            self._inner_obs, self._inner_info = obs, info
            reward += r
            steps += 1
            self._total += 1
            travel += float(np.hypot(*(info["pose"][:2] - prev[:2])))
            self._mark_visited()
            if limit and self._total >= limit:
                truncated = True
            if terminated or truncated:
                reason = "terminated" if terminated else "truncated"
                break
        return reward, steps, travel, reason, bool(terminated), bool(truncated)

    def _replan(self, observed, spec, goal_rc):
        """A path from the estimated pose to ``goal_rc`` on the current map; when that cell is no longer
        reachable (walls seen since are inflated over it), to the reachable cell nearest to it within
        ``blacklist_radius`` (ties: the cheaper); None when there is none."""
        # with the trail passable when the candidate was found so (the explorer's squeeze fallback)
        passable = None if self.candidates.planner.passable is None else trail_mask(self._trail, spec)
        planner = GridPlanner(observed, spec, self.explorer_config.planner, passable)
        dist = planner.distance_from(self._inner_info["pose_estimate"][:2])
        r, c = goal_rc
        if np.isfinite(dist[r, c]):
            return planner.path_to_cell(goal_rc)
        k = int(math.ceil(self.explorer_config.blacklist_radius / spec.resolution))
        H, W = dist.shape
        r0, c0 = max(r - k, 0), max(c - k, 0)
        win = dist[r0:r + k + 1, c0:c + k + 1]
        rr, cc = np.nonzero(np.isfinite(win))
        d2 = (rr + r0 - r) ** 2 + (cc + c0 - c) ** 2
        ok = d2 <= k * k
        if not ok.any():
            return None
        rr, cc, d2 = rr[ok], cc[ok], d2[ok]
        i = np.lexsort((win[rr, cc], d2))[0]
        return planner.path_to_cell((int(rr[i] + r0), int(cc[i] + c0)))

    def _trusted(self, observed):
        agent, config = self.explore.agent, self.config
        if agent.predictor is None or agent.predictor.layer.shape != observed.shape:
            return None
        return trusted_prediction_mask(agent.predictor.layer, observed, float(config["psi_trust"]),
                                       config["psi_trust_chained"])

    def _planning_map(self):
        """The map goals are chosen and planned on: the agent's coarse observed map and its spec."""
        observed, _, spec = self.explore.agent.combined()
        return observed, spec

    def _update_candidates(self) -> None:
        observed, spec = self._planning_map()
        trusted = self._trusted(observed)
        layer = self.explore.agent.predictor.layer if trusted is not None else None
        pose = self._inner_info["pose_estimate"]
        self.candidates = goal_candidates(observed, spec, pose[:2], trusted, layer, heading=float(pose[2]),
                                          max_candidates=int(self.action_space.n), config=self.explorer_config,
                                          skip_trusted=bool(self.config["skip_trusted"]),
                                          blacklist=self._blacklist, looked=self._looked, trail_xy=self._trail)
        self._looked.extend(self.candidates.used_viewpoints)

    def _frontier_left(self, target_rc, observed, spec) -> bool:
        """Whether a frontier cell is still within ``blacklist_radius`` of ``target_rc``."""
        k = int(math.ceil(self.explorer_config.blacklist_radius / spec.resolution))
        r, c = target_rc
        H, W = observed.shape
        r0, r1, c0, c1 = max(r - k - 1, 0), min(r + k + 2, H), max(c - k - 1, 0), min(c + k + 2, W)
        win = observed[r0:r1, c0:c1]
        unknown = win < 0
        if self.config["skip_trusted"]:
            trusted = self._trusted(observed)
            if trusted is not None:
                unknown = unknown & ~trusted[r0:r1, c0:c1]
        fm = frontier_mask(win, predictable=unknown)
        rr, cc = np.nonzero(fm)
        return bool(np.any((rr + r0 - r) ** 2 + (cc + c0 - c) ** 2 <= k * k))

    # ------------------------------------------------------------------ observation
    def _global_pixel(self, xy) -> tuple[int, int]:
        """(row, col) of world point ``xy`` in the (grid-oriented, not yet flipped) global map."""
        spec = self.explore.eval_spec
        H, W = spec.shape
        S = max(H, W)
        G = int(self.config["global_size"])
        rc = spec.world_to_cell(np.asarray(xy, float)[:2])
        r = (float(rc[0]) + (S - H) // 2 + 0.5) * G / S
        c = (float(rc[1]) + (S - W) // 2 + 0.5) * G / S
        return min(max(int(r), 0), G - 1), min(max(int(c), 0), G - 1)

    def _mark_visited(self) -> None:
        self._visited[self._global_pixel(self._inner_info["pose_estimate"])] = True
        self._trail.append(np.asarray(self._inner_info["pose_estimate"][:2], float))

    def _global_map(self) -> np.ndarray:
        observed, predicted, spec = self.explore.agent.combined()
        G = int(self.config["global_size"])
        H, W = observed.shape
        S = max(H, W)
        r0, c0 = (S - H) // 2, (S - W) // 2
        layers = np.zeros((S, S, 3), np.float32)
        layers[r0:r0 + H, c0:c0 + W, 0] = observed == 1
        layers[r0:r0 + H, c0:c0 + W, 1] = observed >= 0
        layers[r0:r0 + H, c0:c0 + W, 2] = (observed < 0) & (predicted >= 0)
        small = cv2.resize(layers, (G, G), interpolation=cv2.INTER_AREA)
        out = np.zeros((G, G, len(GLOBAL_CHANNELS)), np.uint8)
        out[..., 0] = np.where(small[..., 0] > 0, 255, 0)
        out[..., 1] = np.clip(np.rint(small[..., 1] * 255), 0, 255)
        out[..., 2] = np.clip(np.rint(small[..., 2] * 255), 0, 255)
        robot = np.where(self._visited, 128, 0).astype(np.uint8)
        r, c = self._global_pixel(self._inner_info["pose_estimate"])
        robot[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2] = 255
        out[..., 3] = robot
        return np.ascontiguousarray(out[::-1].transpose(2, 0, 1))      # north up, channel first

    def _observation(self) -> dict:
        K = int(self.action_space.n)
        th = float(self._inner_info["pose_estimate"][2])
        limit = int(self.config["max_sim_steps"])
        extra = np.array([math.sin(th), math.cos(th), len(self.candidates) / K,
                          self._total / limit if limit else 0.0], np.float32)
        state = np.clip(np.concatenate([self._inner_obs["state"], extra]), -50, 50).astype(np.float32)
        return {"map": self._inner_obs["map"].copy(),
                "global_map": self._global_map(),
                "candidates": np.clip(self.candidates.features(K), -FEATURE_BOUND, FEATURE_BOUND).ravel(),
                "mask": self.action_masks().astype(np.int8),
                "state": state}

    # ------------------------------------------------------------------ rendering
    def render(self):
        return self.explore.render()

    def close(self):
        self.explore.close()
