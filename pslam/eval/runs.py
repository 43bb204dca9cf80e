"""Drive an :class:`~pslam.agent.slam.rbpf.RBPF` over a CARMEN log (:func:`run_log`) or a simulated
route drive (:func:`run_sim`); used by the CLI, tests, benchmarks."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pslam.agent.slam.map_memory import check_map_memory
from pslam.agent.slam.rbpf import RBPF, RBPFConfig
from pslam.eval.routes import choose_route, drive_route, route_follower


@dataclass
class RunResult:
    """A finished run: the filter, its final best trajectory, timing."""

    slam: RBPF
    timestamps: np.ndarray
    poses: np.ndarray
    online_poses: np.ndarray
    odometry: np.ndarray
    seconds: float
    n_scans: int
    extra: dict = field(default_factory=dict)

    @property
    def ms_per_scan(self) -> float:
        return 1000.0 * self.seconds / max(self.n_scans, 1)


BACKENDS = ("rbpf", "graph")


class GraphSlamView:
    """The filter as the report code sees it (``best_map``, ``config``, ``texture`` ...), with the
    map re-rendered from the back end's optimised poses instead of the best particle's map."""

    def __init__(self, slam: RBPF, backend):
        self._slam, self.backend = slam, backend
        self._map = None

    @property
    def best_map(self):
        if self._map is None:
            self._map = self.backend.render_map()
        return self._map

    def __getattr__(self, name):
        return getattr(self._slam, name)


def check_log_memory(scans, config: RBPFConfig) -> None:
    """Refuse (:class:`~pslam.core.resources.ResourceLimitError`) a log run whose maps cannot fit
    in memory, before it starts: the extent is the odometry's path (increments beyond
    ``max_odometry_jump_m`` dropped, as the filter drops them) plus the grid's usable range."""
    if not scans:
        return
    xy = np.array([s.pose[:2] for s in scans], np.float64).reshape(-1, 2)
    step = np.diff(xy, axis=0)
    jump = ~np.isfinite(step).all(1) | (np.hypot(*step.T) > config.max_odometry_jump_m)
    step[jump] = 0.0
    path = np.vstack([np.zeros(2), np.cumsum(step, axis=0)])
    reach = min(config.grid.usable_range, max(float(s.max_range) for s in scans))
    bounds = (*(path.min(0) - reach), *(path.max(0) + reach))
    check_map_memory(bounds, config.grid.resolution, config.n_particles, "--resolution or --particles",
                     scan_reach_m=reach)


def run_log(log, config: RBPFConfig | None = None, seed: int = 0, max_scans: int | None = None,
            progress=None, drop_no_return: bool = False, backend: str = "rbpf",
            backend_config=None) -> RunResult:
    """Run SLAM over the scans of a :class:`pslam.io.carmen.CarmenLog` (laser pose = robot pose:
    the filter estimates the laser's trajectory, which is what the reference TUM files hold).

    ``drop_no_return``: treat readings at or beyond the log's max range (the SICK's 81.83 / 81.91 m
    "no return" codes: glass, dazzle, open space) as invalid, as GMapping does with readings above
    its ``maxRange``, instead of letting them clear free space up to ``usable_range``. Dropping them
    gives maps without the fans of free space seen through windows, but on freiburg-079 it costs
    accuracy (30 particles, seeds 0-2: ATE 0.47-0.61 m instead of 0.10-0.18 m; the clearing beams
    remove people and glass reflections from the map), so the default keeps them.

    ``backend``: ``"rbpf"`` (the filter alone: the final best particle's path and map) or
    ``"graph"`` (:class:`~pslam.agent.slam.graph_backend.GraphBackend` beside the filter: loop
    closures on submaps and a pose graph; ``poses`` are the optimised nodes, ``online_poses`` the
    back end's estimate as it was at each scan, ``slam.best_map`` the map re-rendered from the
    optimised poses, ``extra["backend"]`` its statistics; ``backend_config`` a
    :class:`~pslam.agent.slam.graph_backend.BackendConfig`). See docs/slam.md for the measured
    difference.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    scans = log.scans if max_scans is None else log.scans[:max_scans]
    check_log_memory(scans, config or RBPFConfig())
    slam = RBPF(config, seed=seed)
    graph = None
    if backend == "graph":
        from pslam.agent.slam.graph_backend import GraphBackend
        graph = GraphBackend(backend_config, slam.config.grid)
    angles_cache = {}
    t0 = time.perf_counter()
    for s in scans:
        key = (len(s.ranges), s.angle_min, s.angle_increment)
        a = angles_cache.get(key)
        if a is None:
            a = angles_cache[key] = s.angles
        ranges = s.ranges
        if drop_no_return:
            ranges = np.where(ranges >= s.max_range, 0.0, ranges)
        slam.process(s.pose, ranges, a, s.max_range, s.timestamp)
        if graph is not None:
            graph.add_scan(slam, ranges, a, s.max_range, s.timestamp)
        if progress is not None:
            progress(1)
    if graph is not None:
        graph.finish(slam)
    dt = time.perf_counter() - t0
    odo = np.array([s.pose for s in scans]).reshape(-1, 3)
    if graph is None:
        ts, poses = slam.trajectory()
        _, online = slam.online_trajectory()
        return RunResult(slam, ts, poses, online, odo, dt, len(scans))
    ts, poses = graph.trajectory()
    return RunResult(GraphSlamView(slam, graph), ts, poses, graph.online_poses(), odo, dt, len(scans),
                     {"backend": graph.stats()})


@dataclass
class SimRunResult:
    """A finished simulated run: SLAM estimate, true and dead-reckoned poses, the world raster."""

    slam: RBPF
    timestamps: np.ndarray
    poses: np.ndarray
    online_poses: np.ndarray
    truth: np.ndarray
    odometry: np.ndarray
    world_occupied: np.ndarray
    world_spec: object
    seconds: float
    n_scans: int
    world_name: str
    extra: dict = field(default_factory=dict)

    @property
    def ms_per_scan(self) -> float:
        return 1000.0 * self.seconds / max(self.n_scans, 1)


#: ``proposal_noise_scale`` of :func:`sim_sensor_config` (the simulator's exact walls and 1 cm lidar).
SIM_PROPOSAL_NOISE_SCALE = 0.15


def sim_sensor_config(env, config: RBPFConfig) -> RBPFConfig:
    """``config`` with the odometry model of the simulator's own sensors (``env``: a
    :class:`~pslam.sim.slam_env.PSlamEnv`), which are known, in place of the defaults chosen for
    the CARMEN logs' much noisier odometry (measured on the office tour, 30 particles, seeds 0 / 1,
    docs/slam.md: ATE 0.060 / 0.034 m instead of 0.061 / 0.076 m, RPE 2.8 / 3.1 mm and 0.085 /
    0.083 deg instead of 12.6 / 12.3 mm and 0.118 / 0.127 deg):

    * **gating** ``linear_update`` 0.1 m / ``angular_update`` 0.05 rad: at 10 Hz and 0.36 m/s,
      consecutive scans are 3.6 cm apart; encoders + FOG over 0.1 m (trans sd ~0.5 mm, heading sd
      ~0.02 deg) are more accurate than a scan match (~1 mm, ~0.05 deg), so matching every scan
      only adds the proposal's jitter (28 draws per metre: RPE 12 mm).
    * **motion noise** from the sensors: ``a3`` = the encoders' per-wheel ``noise_std`` (m/m, an
      upper bound of the forward noise ``noise_std / sqrt 2`` plus the wheel-scale error), floors
      1 mm and 0.5 mrad per processed scan (2-3x the FOG's white noise over a gated interval,
      ``noise_density * sqrt(0.3 s)`` = 0.27 mrad), small rotation alphas (the FOG has no scale
      error; they cover the integration of turns between gyro samples).
    * **gyro bias** (``heading_bias_tau_s`` 10 s) when the gyro drifts (``initial_bias_std`` or
      ``bias_walk`` > 0): a tight heading prior otherwise passes the bias (up to ~2e-3 rad/s here,
      0.01 deg per scan) straight into the estimate (office seed 0: ATE 0.19 m, 1.3 deg mean
      heading error).

    * **proposal spread** ``proposal_noise_scale`` :data:`SIM_PROPOSAL_NOISE_SCALE` (0.15) unless
      ``config`` sets one other than the log default (0.3): the simulator's walls are exact lines
      and its lidar's noise 1 cm, so the draws around a match need half the spread that the real
      logs' clutter and glass do (the real logs are worse with less, docs/slam.md). Session 19,
      ``python benchmarks/sim_backend.py --runs gen:11-30@0 [--rbpf proposal_noise_scale=0.15]``
      (generated offices no setting was chosen on): mean ATE 0.0294 → 0.0189 m, RPE 3.58 → 3.04 mm
      and 0.106 → 0.085 deg (lower on all 20), worst ATE 0.080 → 0.060 m; office seeds 0-14
      0.0196 → 0.0194 m, 0.088 → 0.073 deg (worst 0.100 → 0.079).

    A noiseless env (``noise: False``) keeps these values (floors, not fits to the noise).
    """
    from dataclasses import replace

    from pslam.agent.slam.motion_model import MotionConfig

    enc, gyro = env.encoder_params, env.gyro_params
    motion = MotionConfig(alphas=(0.02, 0.005, max(enc.noise_std, 1e-3), 0.001), min_sd_xy=1e-3,
                          min_sd_theta=5e-4)
    drifts = env.noise and (gyro.initial_bias_std > 0 or gyro.bias_walk > 0)
    spread = config.proposal_noise_scale
    if spread == RBPFConfig.proposal_noise_scale:      # the log default, not the caller's choice
        spread = SIM_PROPOSAL_NOISE_SCALE
    return replace(config, motion=motion, linear_update=0.1, angular_update=0.05,
                   heading_bias_tau_s=10.0 if drifts else 0.0, proposal_noise_scale=spread)


def sim_backend_config():
    """The back end (:class:`~pslam.agent.slam.graph_backend.BackendConfig`) for a filter run with
    :func:`sim_sensor_config`. The log defaults assume the CARMEN
    logs' relative error (RPE ~24 mm and 0.45 deg per metre, a node per scan every ~0.7 m); with
    the simulator's sensors the filter is ~8x tighter (RPE ~3 mm / 0.09 deg per metre) and a node
    is a filter update, every ~0.08 m. Per node:

    * **sequential sds** from the simulator's measured RPE: the position's inflated 2x as the log
      defaults are, ~2 mm per 0.08 m node (``seq_sd_xy`` 1 mm + 12 mm/m); the heading's as
      measured, ~0.6 mrad per node (``seq_sd_theta`` 0.25 mrad + 4 mrad/m + 0.01 rad/rad: a random
      walk of ~0.11 deg per metre, the filter's own heading error there, mean |error| 0.09 deg per
      metre on office seed 2). Inflated 2x too (0.5 mrad + 8 mrad/m), the loop edges bent the
      heading locally: rotation RPE 0.085 / 0.085 / 0.104 deg on office seeds 0-2 against the
      filter's 0.092 on seed 2, and over eleven runs (office seeds 0-4, gen:5-10 seed 0) mean
      rotation RPE 0.097 deg and ATE 0.0266 m, against 0.090 deg and 0.0261 m (before the refit round)
      (docs/slam.md). With the log sds (5 cm / 0.4 deg per node) the loop edges bend the path
      between closures (office seed 0: RPE 12 mm / 0.20 deg instead of 2.8 mm / 0.085 deg);
    * **query** ``query_nodes`` 40: the last ~3 m of nodes, as ``query_travel`` intends;
    * **one refit round** (``refit_rounds`` 1): at the end the loop edges are refined again against
      the submaps re-rendered at the optimised poses. A submap's many closures share the
      distortion of the filter's online increments that drew it, and reinforced each other: over
      the 35 runs outside the tuning set (office seeds 3-14, gen:8-30 seed 0; ``python
      benchmarks/sim_backend.py``) the mean ATE falls from 0.0334 to 0.0255 m, gen:19 / gen:12
      from 0.116 / 0.100 to 0.082 / 0.016 m, at up to 0.002 deg more mean rotation RPE; office
      seed 2 rises from 0.033 to 0.044 m (0.034 since a match on the search window's edge is searched
      again in a wider window). On gen:31-50, run after the choice: mean 0.0281 ->
      0.0234 m, median 0.0253 -> 0.0157, but gen:50 0.054 -> 0.116 (docs/slam.md).

    Loop edges as on the logs: refined closures with the fit's information over the isotropic
    0.05 m / 0.01 rad (docs/slam.md).
    """
    from dataclasses import replace

    from pslam.agent.slam.graph_backend import BackendConfig

    return replace(BackendConfig(), query_nodes=40, seq_sd_xy=0.001, seq_sd_xy_per_m=0.012,
                   seq_sd_theta=2.5e-4, seq_sd_theta_per_m=0.004, seq_sd_theta_per_rad=0.01, refit_rounds=1)


def run_sim(world: str = "office", config: RBPFConfig | None = None, seed: int = 0,
            max_steps: int | None = None, route: str | None = None, sim_config: dict | None = None,
            texture: bool = True, progress=None, sensor_model: bool = True, backend: str = "rbpf",
            backend_config=None) -> SimRunResult:
    """Drive the simulator along one of the world's scripted routes (``route``, default as
    :func:`~pslam.eval.routes.choose_route`; the driver steers with the privileged true pose), run
    SLAM on the encoder + gyro odometry and the lidar, and return the estimate with the truth and
    the dead reckoning of the same encoders + gyro. ``max_steps``: scans at most, the reset scan
    included (default 20,000).

    The map frame is the true start pose (both SLAM and dead reckoning start there), so no
    alignment is needed for the metrics.

    ``sensor_model`` (default): replace ``config``'s odometry model and update gating by the
    simulator's own (:func:`sim_sensor_config`); False runs ``config`` as given.

    ``backend``: ``"rbpf"`` or ``"graph"``, as in :func:`run_log` (``poses`` the back end's
    optimised trajectory, ``online_poses`` its estimate at each scan, ``slam.best_map`` the map
    re-rendered from it, ``extra["backend"]`` its statistics). The back end's nodes are the scans
    the filter updated (``StepInfo.updated``: every ~0.1 m with the sensor model), the others ride
    on the last node. ``backend_config`` default: :func:`sim_backend_config` with the sensor model,
    else the log defaults. The graph's time counts in ``seconds``.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    from pslam.agent.agent import AgentConfig, PSlamAgent
    from pslam.agent.slam.motion_model import EncoderGyroOdometry, WheelParams
    from pslam.sim.slam_env import PSlamEnv

    env = PSlamEnv(world, config=sim_config or {})
    obs, info = env.reset(seed=seed)
    name, waypoints = choose_route(env.world, route)
    driver = route_follower(env, waypoints)
    rp = env.robot_params
    wheel = WheelParams(rp.wheel_radius, rp.track_width, rp.ticks_per_rev)
    config = config or RBPFConfig()
    if sensor_model:
        config = sim_sensor_config(env, config)
    check_map_memory(env.world.bounds, config.grid.resolution, config.n_particles, "--resolution or --particles",
                     scan_reach_m=config.grid.usable_range)
    # the same agent as the exploration envs (bumper-aware odometry → RBPF), without prediction
    agent = PSlamAgent(wheel, env.lidar.config.angles(), env.lidar.config.range_max, env.control_period,
                       info["pose"], config=AgentConfig(particles=config.n_particles, rbpf=config, prediction=False),
                       rng=np.random.default_rng(seed), texture=texture)
    slam = agent.rbpf
    graph = None
    if backend == "graph":
        from pslam.agent.slam.graph_backend import GraphBackend
        if backend_config is None and sensor_model:
            backend_config = sim_backend_config()
        graph = GraphBackend(backend_config, slam.config.grid)
    angles, range_max = env.lidar.config.angles(), float(env.lidar.config.range_max)
    dead_reckoning = EncoderGyroOdometry(wheel, pose=tuple(info["pose"]))   # plain encoders + gyro
    truth, odom = [], []
    t_slam = 0.0

    def record(obs, info, pose_odo):
        nonlocal t_slam
        t0 = time.perf_counter()
        step = agent.observe(obs)
        if graph is not None:
            graph.add_scan(slam, obs["lidar_ranges"], angles, range_max, slam.timestamps[-1],
                           keyframe=step.updated)
        t_slam += time.perf_counter() - t0
        truth.append(np.asarray(info["pose"], np.float64).copy())
        odom.append(pose_odo.copy())
        if progress is not None:
            progress(1)

    record(obs, info, dead_reckoning.pose.copy())
    steps = max_steps or 20000                      # scans, the reset scan included
    for step_obs, _, _, _, step_info in drive_route(env, driver, obs, info, steps - 1):
        pose_odo = dead_reckoning.step(step_obs["encoder_ticks"], step_obs["gyro"], env.control_period)
        record(step_obs, step_info, pose_odo)
    n = len(truth)
    extra = {"route": name, "control_period": env.control_period}
    view = slam
    if graph is None:
        ts, poses = slam.trajectory()
        _, online = slam.online_trajectory()
    else:
        t0 = time.perf_counter()
        graph.finish(slam)
        t_slam += time.perf_counter() - t0
        ts, poses = graph.trajectory()
        online = graph.online_poses()
        view = GraphSlamView(slam, graph)
        extra["backend"] = graph.stats()
    occ, spec = env.world.occupancy_raster(slam.config.grid.resolution)
    env.close()
    return SimRunResult(view, ts, poses, online, np.array(truth), np.array(odom), occ, spec, t_slam, n,
                        env.world.name, extra)
