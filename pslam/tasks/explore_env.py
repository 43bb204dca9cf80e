"""Exploration environment: the simulator with the P-SLAM agent running inside, rewarded by the
accuracy of its combined (observed ∪ predicted) map."""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pslam.core.geometry import GridSpec, wrap_angle
from pslam.sim.options import dataclass_from, merge_config, require_positive
from pslam.sim.slam_env import PSlamEnv
from pslam.tasks.map_scoring import map_layers, scored_truth, window_kernel

#: Documented defaults of the ``config`` argument (see :class:`PSlamExploreEnv`).
EXPLORE_CONFIG: dict[str, Any] = {
    "sim": {},                    # PSlamEnv config overrides (sensors, robot, start, ...)
    "slam": "rbpf",               # "rbpf": P-SLAM's particle filter; "oracle": map at the true pose (fast training)
    "particles": 30,              # RBPF particles
    "prediction": True,           # run the structure predictor
    "predict_every": 10,          # steps between predictor calls
    "prediction_factor": 2,       # prediction/evaluation raster = SLAM grid (0.05 m) × this
    "predictor": {},              # PredictorConfig overrides, on top of EXPLORE_PREDICTOR
    "s2_weight": 1.0,             # weight of the hypotheses' sensor model S2 in the particle weights (0: plain RBPF)
    "proposal": "improved",       # RBPF proposal: "improved" (scan matching) or "motion" (odometry, FastSLAM 1)
    "reward": "prediction",       # "prediction": combined-map accuracy; "coverage": observed cells only
    "wrong_weight": 1.0,          # reward units per m² that newly became wrong
    "collision_penalty": 1.0,     # per step with wall contact
    "time_penalty": 0.01,         # per step
    "coverage_goal": 0.95,        # terminate when the combined map covers this share of the reachable floor
    "crop_size": 64,              # pixels of the egocentric map image (square)
    "crop_resolution": 0.15,      # metres per pixel of the egocentric map image
    "map_margin": 1.0,            # m added around the world's bounds for the agent's fixed map extent
}

#: PredictorConfig settings of the exploration envs that differ from the predictor's own defaults:
#: a window with no corner registers on its wall ends (door jambs), so that rooms seen only
#: through their doors along a corridor ahead are predicted. Measured: prediction-aware exploration
#: saves 18.4 % of the travel to 85 % combined coverage on the office (seeds 0-2) and 16.7 % on
#: generated offices (seeds 0-5) with it, 9.1 % and 23.2 % without (`pslam compare explorers`);
#: known-pose predicted-occupied precision drops from 99.2 % / 87.6 % (office / generated) to
#: 85.4 % / 81.3 % (`pslam eval hitrate --worlds office,gen:0-4 --predictor ends_fallback=true`).
#: The walls' alignment to observed wall lines and the registration's right-angle snapping (session
#: 20) are off here: the explorers, the shipped policy and their published figures were measured
#: without them.
EXPLORE_PREDICTOR = {"ends_fallback": True, "align_walls": False, "registration": {"snap_deg": 0.0}}


def explore_predictor(overrides) -> dict:
    """:data:`EXPLORE_PREDICTOR` with the user's ``PredictorConfig`` overrides on top (a sub-config
    section such as ``registration`` merged key by key)."""
    out = {**EXPLORE_PREDICTOR, **overrides}
    for key, value in EXPLORE_PREDICTOR.items():
        if isinstance(value, dict) and isinstance(overrides.get(key), dict):
            out[key] = {**value, **overrides[key]}
    return out

MAP_CHANNELS = ("occupied", "unknown", "predicted_occupied", "predicted_free")
STATE_FIELDS = ("speed_mps", "yaw_rate_rps", "gyro_rps", "explored_share", "predicted_share")
SLAM_MODES = ("rbpf", "oracle")


class PSlamExploreEnv(gym.Env):
    """Exploration with P-SLAM inside: the policy sees the agent's own map, never the truth.

    ## Description
    Wraps :class:`~pslam.sim.slam_env.PSlamEnv`. Every step the simulated sensors feed the
    P-SLAM agent (:class:`~pslam.agent.agent.PSlamAgent`: RBPF SLAM on encoders + gyro + lidar,
    and every ``predict_every`` steps the structure predictor on the best particle's map, with
    :data:`EXPLORE_PREDICTOR` under ``config["predictor"]``). The agent knows its start pose, so
    its map frame is the world frame.

    ``config["slam"]`` picks the mapping: ``"rbpf"`` (default) the particle filter above;
    ``"oracle"`` a fast training mode: the scans are integrated into one occupancy grid (the same
    kind and :class:`~pslam.agent.slam.occupancy_grid.GridConfig`) at the simulator's *true* pose
    (:class:`~pslam.agent.known_pose.KnownPoseAgent`, no particle filter, no S2), with the same
    predictor on the same schedule. Observation, reward and info are defined as in RBPF mode
    (``pose_estimate`` is then the true pose, ``pose_error_m`` 0). Several times the steps/s of RBPF
    mode; the predictor is then most of a step (``benchmarks/bench_oracle.py``).

    In both modes the agent keeps its combined map up to date in the window the step changed (the
    scan's reach, the predictor's changed cells, a change of best particle's differing tiles:
    ``agent.changed_region()``), and the reward's per-cell bookkeeping, the running counts and the
    map image are updated there only, with the result of the full recomputation; ``cells_touched``
    is the size of that window (cells of the evaluation raster), which does not grow with the map
    (the predictor call every ``predict_every`` steps still works on the whole raster).

    ## Action Space
    As :class:`PSlamEnv`: ``Box(-1, 1, (2,), float32)``, normalised (v, ω).

    ## Observation Space
    ``Dict``:

    * ``map`` — (4, S, S) uint8: egocentric crop (S = ``crop_size``, ``crop_resolution`` m/px) of the
      agent's map around its *estimated* pose, heading up; channels (0/255): occupied, unknown
      (neither observed nor predicted), predicted-occupied, predicted-free;
    * ``state`` — (5,) float32: estimated speed (m/s) and yaw rate (rad/s) from odometry, mean gyro
      (rad/s), explored share and predicted share of the map's evaluated cells.

    ## Rewards (all terms in ``info["reward_terms"]``)
    On the evaluation raster (the prediction raster, default 0.1 m), with C_t the cells whose
    combined state (observed, else predicted) equals the ground truth and W_t the known cells that
    disagree, over the evaluated cells (walls and the building's floor, reachable or not)::

        r_t = a·|C_t \\ C_{t-1}|  −  wrong_weight · a·|W_t \\ W_{t-1}|  −  collision_penalty·[contact]  −  time_penalty

    with ``a`` the cell area (m²). A correct prediction earns its cells' area without travel; a
    wrong one costs when it is made (and a cell that flips from correct to wrong costs once).
    With ``reward="coverage"`` C_t counts observed cells only (any state) and W_t is empty.

    ## Episode End
    Terminated when the combined map covers ``coverage_goal`` of the reachable floor;
    truncated by ``max_episode_steps``.

    ## Info
    ``reward_terms``; ``coverage`` (combined), ``coverage_observed``, ``coverage_correct``
    (privileged: share of the reachable floor whose combined-map state is right); ``explored_area_m2`` and
    ``predicted_area_m2``; ``first_prediction_hit_rate`` (of the cells predicted before they were
    first observed, the share whose *first* predicted state matched the state first observed — a
    prediction counts even if its hypothesis was retired before the robot got there; one number over
    both classes; None before any) and ``cells_scored`` (how many cells it is over). It is not the
    *cell hit rate* of :mod:`pslam.eval.hitrate` (``pslam eval hitrate``), which scores the
    prediction standing when a cell is first observed against the cell's state in the final map,
    per class (precision of predicted-occupied and predicted-free cells) and with a one-cell
    tolerance; ``hypotheses`` (active / confirmed / retired counts) and
    ``hypothesis_hit_rate`` (confirmed / (confirmed + retired), None before any); privileged:
    ``pose`` (true), ``pose_estimate``, ``pose_error_m``, ``collision``.

    ## Arguments
    ``world`` as :class:`PSlamEnv` (not ``"random"`` with ``prediction_factor`` changes);
    ``config``: overrides of :data:`EXPLORE_CONFIG` (``slam``: ``"rbpf"`` or ``"oracle"``, see the
    description); ``render_mode``: ``"rgb_array"`` or None.

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, world="office", config: dict | None = None, render_mode: str | None = None):
        super().__init__()
        self.config = config = merge_config(EXPLORE_CONFIG, config)
        require_positive(config, ("particles", "predict_every", "prediction_factor", "crop_resolution"))
        require_positive(config, ("map_margin", "s2_weight"), allow_zero=True)
        if config["slam"] not in SLAM_MODES:
            raise ValueError(f"config.slam: expected 'rbpf' or 'oracle', got {config['slam']!r}")
        if config["proposal"] not in ("improved", "motion"):
            raise ValueError(f"config.proposal: expected 'improved' or 'motion', got {config['proposal']!r}")
        if config["reward"] not in ("prediction", "coverage"):
            raise ValueError(f"config.reward: expected 'prediction' or 'coverage', got {config['reward']!r}")
        if not (0 < config["coverage_goal"] <= 1):
            raise ValueError(f"config.coverage_goal: must be in (0, 1], got {config['coverage_goal']!r}")
        if int(config["crop_size"]) < 36:
            raise ValueError("config.crop_size: must be >= 36 pixels (SB3's CNN needs 36x36)")
        if config["sim"].get("action_mode", "velocity") != "velocity":
            raise ValueError("config.sim.action_mode: the exploration envs take normalised (v, ω) only")
        self.render_mode = render_mode
        self.sim = PSlamEnv(world, config=config["sim"], render_mode=render_mode)
        s = int(config["crop_size"])
        self.action_space = self.sim.action_space
        self.observation_space = spaces.Dict({
            "map": spaces.Box(0, 255, (len(MAP_CHANNELS), s, s), np.uint8),
            "state": spaces.Box(-50.0, 50.0, (len(STATE_FIELDS),), np.float32),
        })
        self.agent = None
        self._oracle = config["slam"] == "oracle"
        self._check_memory()

    # ------------------------------------------------------------------ setup
    #: Bytes per cell of the evaluation raster (truth, masks, the two maps, the map image, temporaries).
    EVAL_BYTES_PER_CELL = 40

    def _check_memory(self) -> None:
        """Refuse (:class:`~pslam.core.resources.ResourceLimitError`) an env whose particles' maps
        and evaluation rasters over the world cannot fit in memory, before any is made."""
        from pslam.agent.slam.map_memory import check_map_memory
        from pslam.agent.slam.rbpf import RBPFConfig

        config, grid = self.config, RBPFConfig().grid
        m = float(config["map_margin"])
        xmin, ymin, xmax, ymax = self.sim.world.bounds
        bounds = (xmin - m, ymin - m, xmax + m, ymax + m)
        eval_res = grid.resolution * int(config["prediction_factor"])
        eval_cells = (bounds[2] - bounds[0]) * (bounds[3] - bounds[1]) / eval_res ** 2
        check_map_memory(bounds, grid.resolution, 1 if self._oracle else int(config["particles"]),
                         'config["particles"] (or use a smaller world)', scan_reach_m=grid.usable_range,
                         extra_bytes=eval_cells * self.EVAL_BYTES_PER_CELL)

    def _build_agent(self, start_pose):
        from pslam.agent.agent import AgentConfig, PSlamAgent
        from pslam.agent.prediction.predictor import PredictorConfig
        from pslam.agent.prediction.structure_likelihood import S2Config
        from pslam.agent.slam.motion_model import WheelParams
        from pslam.agent.slam.rbpf import RBPFConfig

        config, sim = self.config, self.sim
        rp = sim.robot_params
        predictor = dataclass_from(PredictorConfig, explore_predictor(config["predictor"]), "predictor")
        agent_config = AgentConfig(particles=int(config["particles"]), prediction=bool(config["prediction"]),
                                   predict_every=int(config["predict_every"]),
                                   prediction_factor=int(config["prediction_factor"]), predictor=predictor,
                                   s2=S2Config(weight=float(config["s2_weight"])),
                                   rbpf=replace(RBPFConfig(), proposal=config["proposal"]))
        m = float(config["map_margin"])
        xmin, ymin, xmax, ymax = sim.world.bounds
        wheel = WheelParams(rp.wheel_radius, rp.track_width, rp.ticks_per_rev)
        bounds = (xmin - m, ymin - m, xmax + m, ymax + m)
        if self._oracle:
            from pslam.agent.known_pose import KnownPoseAgent
            self.agent = KnownPoseAgent(wheel, sim.lidar.config.angles(), sim.lidar.config.range_max,
                                        sim.control_period, start_pose, bounds=bounds, config=agent_config)
        else:
            self.agent = PSlamAgent(wheel, sim.lidar.config.angles(), sim.lidar.config.range_max, sim.control_period,
                                    start_pose, bounds=bounds, config=agent_config, rng=self.np_random)

    def _build_truth(self, spec: GridSpec, start_pose) -> None:
        """Ground truth on the evaluation raster (:func:`~pslam.tasks.map_scoring.scored_truth`).

        Kept for the next reset while the world object, the raster, the start pose and the robot's
        radius stay the same (a fixed world with a fixed start: every reset after the first)."""
        world = self.sim.world
        radius = self.sim.robot_params.radius
        key = (spec, tuple(float(v) for v in start_pose), float(radius))
        cached = getattr(self, "_truth_cache", None)
        if cached is not None and cached[0] is world and cached[1] == key:
            self.eval_spec = spec
            self.cell_area = spec.cell_area
            self._set_truth(*cached[2])
            return
        truth, reachable = scored_truth(world, spec, start_pose, radius)
        self.eval_spec = spec
        self.cell_area = spec.cell_area
        self._truth_cache = (world, key, (truth, reachable))      # one entry: the current world's
        self._set_truth(truth, reachable)

    def _set_truth(self, truth: np.ndarray, reachable: np.ndarray) -> None:
        """The scored raster (1 wall, 0 floor, -1 don't-care), the reachable floor mask and the
        coverages' denominators, which depend on nothing else (computed once, not every step)."""
        self.truth = truth
        self.evaluated = truth >= 0
        self.reachable = reachable
        self._n_reach = max(1, int(reachable.sum()))
        self._n_eval = max(1, int(self.evaluated.sum()))

    def _feed(self, obs, sim_info) -> None:
        """One step of the agent: the sensors, and in oracle mode the true pose to map at."""
        if self._oracle:
            self.agent.observe(obs, sim_info["pose"])
        else:
            self.agent.observe(obs)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        sim_seed = int(self.np_random.integers(2 ** 31 - 1))
        obs, info = self.sim.reset(seed=sim_seed)
        self._build_agent(info["pose"])
        self._feed(obs, info)
        observed, predicted, spec = self.agent.combined()
        self._build_truth(spec, info["pose"])
        shape = spec.shape
        self._correct = np.zeros(shape, bool)
        self._wrong = np.zeros(shape, bool)
        self._first_pred = np.full(shape, -1, np.int8)
        self._scored = np.zeros(shape, bool)
        self._hits = 0
        self._scored_n = 0
        self._prev_odom = self.agent.odometry_pose
        self._estimates = [self.agent.pose.copy()]
        terms, cov = self._score(observed, predicted, collision=False)
        return self._observation(obs, observed, predicted, self.agent.odometry_pose), \
            self._info(info, terms, cov, observed, predicted)

    def step(self, action):
        obs, _, _, truncated, info = self.sim.step(action)
        self._feed(obs, info)
        observed, predicted, _ = self.agent.combined_live()
        region = self.agent.changed_region()
        terms, cov = self._score(observed, predicted, info["collision"], region)
        odom = self.agent.odometry_pose
        self._estimates.append(self.agent.pose.copy())
        out = self._observation(obs, observed, predicted, odom)
        self._prev_odom = odom
        reward = float(sum(terms.values()))
        terminated = bool(cov[0] >= self.config["coverage_goal"])
        return out, reward, terminated, truncated, self._info(info, terms, cov, observed, predicted)

    # ------------------------------------------------------------------ reward
    def _score(self, observed, predicted, collision: bool, region=None):
        """The reward terms and coverages of the new maps; updates the per-cell bookkeeping, the
        counts the observation and info report and (``region``) the map image. ``region``: ``(rows,
        cols)`` slices outside which ``observed`` and ``predicted`` are those of the previous call
        (then only that window is recomputed, with the same result); None: recompute everything."""
        config = self.config
        if region is not None:
            return self._score_window(observed, predicted, collision, region)
        ev = self.evaluated
        state = np.where(observed >= 0, observed, predicted)      # the combined map
        if config["reward"] == "prediction":
            correct = ev & (state == self.truth)
            wrong = ev & (state >= 0) & (state != self.truth)
        else:
            correct = ev & (observed >= 0)
            wrong = np.zeros_like(correct)
        new_correct = int(np.count_nonzero(correct & ~self._correct))
        new_wrong = int(np.count_nonzero(wrong & ~self._wrong))
        self._correct, self._wrong = correct, wrong
        # first-prediction hit rate: the first predicted state of a cell, scored when the cell is first observed
        fresh = (predicted >= 0) & (self._first_pred < 0) & (observed < 0)
        self._first_pred[fresh] = predicted[fresh]
        now = (observed >= 0) & (self._first_pred >= 0) & ~self._scored
        if now.any():
            self._hits += int(np.count_nonzero(observed[now] == self._first_pred[now]))
            self._scored_n += int(np.count_nonzero(now))
            self._scored |= now
        known, pred_only = observed >= 0, (observed < 0) & (predicted >= 0)
        self._counts = np.array([
            np.count_nonzero((state >= 0) & self.reachable), np.count_nonzero(known & self.reachable),
            np.count_nonzero((state == self.truth) & self.reachable), np.count_nonzero(known),
            np.count_nonzero(pred_only), np.count_nonzero(known & ev), np.count_nonzero(pred_only & ev)], np.int64)
        self._maps = (observed.copy(), predicted.copy())         # the maps scored (the agent updates its own)
        self.cells_touched = observed.size
        self._img = None                                           # rebuilt by _observation
        return self._terms(new_correct, new_wrong, collision)

    def _score_window(self, observed, predicted, collision: bool, region):
        """:meth:`_score` on the ``region`` window only (one pass of :func:`~pslam.tasks.map_scoring.window_kernel`)."""
        (r0, r1, _), (c0, c1, _) = (sl.indices(n) for sl, n in zip(region, observed.shape))
        old_obs, old_pred = self._maps
        if self._img is None:                                      # (a full _score without _observation)
            self._img = map_layers(old_obs, old_pred)
        out = window_kernel(r0, r1, c0, c1, observed, predicted, old_obs, old_pred, self.truth, self.evaluated,
                             self.reachable, self._correct, self._wrong, self._first_pred, self._scored, self._img,
                             self.config["reward"] == "coverage")
        self._hits += int(out[2])
        self._scored_n += int(out[3])
        self._counts += out[4:]
        self.cells_touched = (r1 - r0) * (c1 - c0)
        return self._terms(int(out[0]), int(out[1]), collision)

    def _terms(self, new_correct: int, new_wrong: int, collision: bool):
        config = self.config
        n_reach = self._n_reach
        cov = (float(self._counts[0]) / n_reach, float(self._counts[1]) / n_reach, float(self._counts[2]) / n_reach)
        terms = {
            "correct": self.cell_area * new_correct,
            "wrong": -config["wrong_weight"] * self.cell_area * new_wrong,
            "collision": -config["collision_penalty"] if collision else 0.0,
            "time": -config["time_penalty"],
        }
        return terms, cov

    # ------------------------------------------------------------------ observation
    def _observation(self, obs, observed, predicted, odom) -> dict:
        s = int(self.config["crop_size"])
        if self._img is None:
            self._img = map_layers(observed, predicted)
        x, y, th = (float(v) for v in self.agent.pose)
        spec = self.eval_spec
        res_c, res_m = float(self.config["crop_resolution"]), spec.resolution
        c, sn = math.cos(th), math.sin(th)
        k = res_c / res_m
        cu = cv = (s - 1) / 2.0
        # output pixel (u, v) -> robot frame (forward = up, left = -u) -> world -> map pixel (col, row)
        # x_r = (cv - v)·res_c, y_r = (cu - u)·res_c ; X = x + c·x_r - sn·y_r ; Y = y + sn·x_r + c·y_r
        a_u, a_v = sn * k, -c * k            # d col / du, d col / dv
        b_u, b_v = -c * k, -sn * k           # d row / du, d row / dv
        col_r = (x - spec.origin_x) / spec.resolution - 0.5   # the robot's pixel in the map image, as
        row_r = (y - spec.origin_y) / spec.resolution - 0.5   # GridSpec.world_to_pixel
        col0 = col_r - a_u * cu - a_v * cv
        row0 = row_r - b_u * cu - b_v * cv
        M = np.array([[a_u, a_v, col0], [b_u, b_v, row0]], np.float64)
        crop = cv2.warpAffine(self._img, M, (s, s), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 255, 0, 0))
        dx, dy = odom[0] - self._prev_odom[0], odom[1] - self._prev_odom[1]
        dt = self.sim.control_period
        ds = dx * math.cos(self._prev_odom[2]) + dy * math.sin(self._prev_odom[2])
        dth = float(wrap_angle(odom[2] - self._prev_odom[2]))
        ev = self._n_eval
        state = np.array([ds / dt, dth / dt, float(obs["gyro"].sum() / len(obs["gyro"])),
                          int(self._counts[5]) / ev, int(self._counts[6]) / ev], np.float32)
        return {"map": np.ascontiguousarray(crop.transpose(2, 0, 1)), "state": np.minimum(np.maximum(state, -50), 50)}

    def _info(self, sim_info, terms, cov, observed, predicted) -> dict:
        counts = self.agent.predictor.layer.counts() if self.agent.predictor is not None else \
            {"active": 0, "confirmed": 0, "retired": 0}
        decided = counts.get("confirmed", 0) + counts.get("retired", 0)
        est = self.agent.pose
        a = self.cell_area
        return {
            "reward_terms": terms,
            "coverage": cov[0], "coverage_observed": cov[1], "coverage_correct": cov[2],
            "explored_area_m2": a * float(self._counts[3]),
            "predicted_area_m2": a * float(self._counts[4]),
            "first_prediction_hit_rate": self._hits / self._scored_n if self._scored_n else None,
            "cells_scored": self._scored_n,
            "hypotheses": counts,
            "hypothesis_hit_rate": counts.get("confirmed", 0) / decided if decided else None,
            "pose": sim_info["pose"], "pose_estimate": est,
            "pose_error_m": float(np.hypot(*(est[:2] - sim_info["pose"][:2]))),
            "collision": sim_info["collision"],
        }

    # ------------------------------------------------------------------ rendering
    def map_image(self, height: int) -> np.ndarray:
        """The agent's combined map (RGB, north up, ``height`` pixels tall) with its estimated
        trajectory; colours as :func:`pslam.eval.visualize.map_image`."""
        from pslam.eval.visualize import map_image

        observed, predicted, spec = self.agent.combined()
        traj = np.asarray(self._estimates)[:, :2]
        return map_image(observed, predicted, spec, scale=height / observed.shape[0],
                         trajectories={"estimate": (traj, (40, 90, 220))})

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        left = self.sim.render()
        return np.hstack([left, self.map_image(left.shape[0])])

    def close(self):
        self.sim.close()
