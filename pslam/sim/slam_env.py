"""The base simulation environment: a Pioneer-3DX-like robot with encoders, gyro and lidar."""
from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pslam.core.geometry import Pose2D
from pslam.core.resources import require_memory
from pslam.sim.coverage import CoverageMap
from pslam.sim.lidar import Lidar, LidarConfig, RayCaster
from pslam.sim.options import dataclass_from, merge_config, require_positive
from pslam.sim.render import TopDownRenderer
from pslam.sim.robot import DiffDriveRobot, RobotParams, build_space
from pslam.sim.sensors import EncoderParams, Gyro, GyroParams, WheelEncoders
from pslam.sim.world.loading import load_world
from pslam.sim.world.world import World, WorldFileError

#: Documented defaults of the ``config`` argument (see :class:`PSlamEnv`).
DEFAULT_CONFIG: dict[str, Any] = {
    "control_period": 0.1,        # s per env step
    "substeps": 5,                # physics substeps per step (2.4 cm at top speed: no tunnelling)
    "action_mode": "velocity",    # "velocity": (v, ω) normalised; "wheels": (left, right) normalised
    "noise": True,                # False: noiseless encoders, gyro and lidar (for tests)
    "start": "start",             # name of a world pose, [x, y, heading_deg], or "random"
    "robot": {},                  # RobotParams overrides
    "lidar": {},                  # LidarConfig overrides
    "encoder": {},                # EncoderParams overrides
    "gyro": {},                   # GyroParams overrides
    "generator": {},              # OfficeParams overrides when world == "random"
    "generator_seeds": None,      # world == "random": [lo, hi) draws each floor as generate_office(seed), seed in range
    "coverage_resolution": 0.1,   # m, raster of the reward's footprint coverage
    "collision_penalty": 1.0,     # reward units (m²) subtracted on a step with wall contact
    "render": {"pixels_per_metre": 30.0, "ray_stride": 4, "trajectory": True},
}

GYRO_BOUND = 20.0  # rad/s, observation-space bound of the gyro samples (measured values are clipped)


def _seed_range(value) -> tuple[int, int] | None:
    """``config.generator_seeds``: ``None`` or ``[lo, hi)`` with integers 0 <= lo < hi."""
    if value is None:
        return None
    try:
        lo, hi = (int(v) for v in value)
        ok = 0 <= lo < hi and [lo, hi] == [float(v) for v in value]
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"config.generator_seeds: expected [lo, hi) with integers 0 <= lo < hi, got {value!r}")
    return lo, hi


class PSlamEnv(gym.Env):
    """2-D indoor world with a differential-drive robot carrying wheel encoders, a gyro and a lidar.

    ## Description
    A pymunk simulation of a Pioneer 3-DX-like robot (see :mod:`pslam.sim.robot`) among the
    static walls of a world (:mod:`pslam.sim.world.world`). Each step applies the action for
    ``control_period`` seconds (``substeps`` physics substeps, acceleration-limited) and returns
    what the robot's own sensors measured. It never observes its true pose.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``; out-of-range values are clipped, NaN/inf raise ``ValueError``.

    | mode (``action_mode``) | index 0 | index 1 |
    |---|---|---|
    | ``velocity`` (default) | forward speed / ``max_speed`` (1.2 m/s) | yaw rate / ``max_yaw_rate`` (300 °/s), CCW |
    | ``wheels`` | left wheel speed / ``max_wheel_speed`` | right wheel speed / ``max_wheel_speed`` |

    ## Observation Space
    ``Dict``:

    | key | shape, dtype | meaning |
    |---|---|---|
    | ``lidar_ranges`` | (N,) float32 | metres; ``range_max``: no return (clears free space only); 0: invalid/dropout |
    | ``lidar_colors`` | (3N,) uint8 | RGB of the wall each beam hit, interleaved (``.reshape(-1, 3)``); 0: none |
    | ``encoder_ticks`` | (2,) int32 | [left, right] encoder ticks since the previous step (slip included) |
    | ``gyro`` | (K,) float32 | yaw-rate samples (rad/s, CCW), evenly spaced over the step (K = period × rate) |
    | ``bumper`` | (1,) int8 | 1 when the bumper ring (the P3-DX's) touched a wall this step: encoders may slip |

    Beam i points at ``env.unwrapped.lidar.config.angles()[i]`` radians, counter-clockwise from the
    heading (first beam at -fov/2, as in CARMEN). Wheel geometry for odometry:
    ``env.unwrapped.robot.params`` (``wheel_radius``, ``track_width``, ``ticks_per_rev``).

    ## Rewards
    Floor area (m²) newly swept by the *true* lidar footprint this step, minus
    ``collision_penalty`` when the robot touched a wall. (The ``-Explore`` environments reward the
    accuracy of the agent's own map instead: :class:`~pslam.tasks.explore_env.PSlamExploreEnv`.)

    ## Starting State
    The world's ``start`` pose (or ``config["start"]``: another named pose, ``[x, y, heading_deg]``,
    or ``"random"`` for a uniformly drawn free pose), at rest. ``world="random"`` generates a new
    office floor from ``np_random`` on every reset; with ``config["generator_seeds"] = [lo, hi)``
    the floor is ``generate_office(seed)`` for a seed drawn in that range (the same world as the
    ``gen:SEED`` source of ``pslam eval``), so that training and evaluation worlds can be kept
    apart by seed.

    ## Episode End
    No termination; truncation by the registered ``max_episode_steps``.

    ## Info (privileged: for evaluation only, never feed it to a policy or the SLAM agent)
    ``pose`` true [x, y, theta] (world frame, m/rad); ``collision`` (bool, wall contact this
    step); ``new_area`` and ``seen_area`` (m²); ``true_ranges`` noiseless ranges (inf = no hit).

    ## Arguments
    ``world``: built-in name (``office``, ``l_corridor``), a world/ROS-map YAML path, a
    :class:`World`, or ``"random"``. ``config``: overrides of :data:`DEFAULT_CONFIG` (nested dicts
    merge, each value checked against its default's type by :mod:`pslam.sim.options`: no string
    for a bool, finite numbers, sections as mappings; the merged dictionary is
    ``env.unwrapped.config``). ``render_mode``: ``"rgb_array"`` or None.

    ## Version History
    * v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, world: str | World = "office", config: dict | None = None,
                 render_mode: str | None = None):
        super().__init__()
        config = merge_config(DEFAULT_CONFIG, config)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: {render_mode!r} is not one of {self.metadata['render_modes']}")
        if config["action_mode"] not in ("velocity", "wheels"):
            raise ValueError(f"config.action_mode: expected 'velocity' or 'wheels', got {config['action_mode']!r}")
        require_positive(config, ("control_period", "substeps", "coverage_resolution"))
        self.config = config
        self.render_mode = render_mode
        self.control_period = float(config["control_period"])
        self.substeps = int(config["substeps"])
        self.noise = bool(config["noise"])
        self.robot_params = dataclass_from(RobotParams, config["robot"], "robot")
        self.lidar_config = dataclass_from(LidarConfig, config["lidar"], "lidar")
        if self.lidar_config.mount_x != 0.0:
            raise ValueError("config.lidar.mount_x: only 0 (lidar at the robot's centre) is supported so far")
        self.encoder_params = dataclass_from(EncoderParams, config["encoder"], "encoder")
        self.gyro_params = dataclass_from(GyroParams, config["gyro"], "gyro")
        self._random_world = isinstance(world, str) and world == "random"
        if self._random_world:
            from pslam.sim.world.office_generator import OfficeParams, generate_office
            self._office_params = dataclass_from(OfficeParams, config["generator"], "generator")
            self._generate = generate_office
            self._generator_seeds = _seed_range(config["generator_seeds"])
            world = generate_office(np.random.default_rng(0), params=self._office_params)
        elif not isinstance(world, World):
            world = load_world(world, clearance=self.robot_params.radius)
        self.gyro = Gyro(self.gyro_params, self.control_period)
        k, n = self.gyro.samples_per_step, self.substeps   # the physics substep each gyro sample reads
        self._gyro_idx = np.minimum(((np.arange(k) + 0.5) * n / k).astype(int), n - 1)
        self.encoders = WheelEncoders(self.encoder_params, self.robot_params.metres_per_tick)
        self._set_world(world)

        n = self.lidar_config.num_beams
        tick_bound = np.iinfo(np.int32).max
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = spaces.Dict({
            "lidar_ranges": spaces.Box(0.0, self.lidar_config.range_max, (n,), np.float32),
            "lidar_colors": spaces.Box(0, 255, (3 * n,), np.uint8),   # flat: SB3 policies take 1-D vectors
            "encoder_ticks": spaces.Box(-tick_bound, tick_bound, (2,), np.int32),
            "gyro": spaces.Box(-GYRO_BOUND, GYRO_BOUND, (self.gyro.samples_per_step,), np.float32),
            "bumper": spaces.MultiBinary(1),
        })
        self._trajectory: list[tuple[float, float]] = []
        self._last_scan = None

    # ------------------------------------------------------------------ world setup
    #: Bytes per cell of the world rasters at ``coverage_resolution`` (raster, floor, seen, the
    #: random start's distance transform and labels).
    RASTER_BYTES_PER_CELL = 16

    def _check_memory(self, world: World) -> None:
        """Refuse (:class:`~pslam.core.resources.ResourceLimitError`) a world whose rasters at
        ``config["coverage_resolution"]`` cannot fit in memory, before any is made."""
        res = float(self.config["coverage_resolution"])
        xmin, ymin, xmax, ymax = world.bounds
        cells = math.ceil((xmax - xmin) / res + 4) * math.ceil((ymax - ymin) / res + 4)
        require_memory(cells * self.RASTER_BYTES_PER_CELL,
                       f"world '{world.name}' ({xmax - xmin:g} m x {ymax - ymin:g} m) at {res:g} m per cell",
                       'config["coverage_resolution"] (or use a smaller world)')

    def _set_world(self, world: World) -> None:
        self._check_memory(world)
        self.world = world
        segments = world.segments()
        self.space = build_space(segments)
        self.raycaster = RayCaster(segments, world.segment_colors())
        self.lidar = Lidar(self.lidar_config, self.raycaster)
        self.robot = DiffDriveRobot(self.space, self.robot_params, world.start)
        occ, spec = world.occupancy_raster(self.config["coverage_resolution"])
        self.coverage = CoverageMap(~occ & world.known_raster(spec), spec)
        self._renderer = None
        self._free_cells = None

    def _start_pose(self) -> Pose2D:
        start = self.config["start"]
        if isinstance(start, str) and start == "random":
            if self._free_cells is None:
                free, spec = self.world.free_raster(0.1, clearance=self.robot_params.radius + 0.05)
                self._free_cells = (np.argwhere(free), spec)
            cells, spec = self._free_cells
            if not len(cells):
                raise ValueError(f"config.start: world '{self.world.name}' has no free cell for a random start")
            rc = cells[self.np_random.integers(len(cells))]
            x, y = spec.cell_to_world(rc)
            return Pose2D(x, y, self.np_random.uniform(-math.pi, math.pi))
        if isinstance(start, str):
            if start not in self.world.poses:
                raise ValueError(f"config.start: world '{self.world.name}' has no pose {start!r} "
                                 f"(poses: {', '.join(self.world.poses) or 'none'})")
            return self.world.poses[start]
        try:
            x, y, h = (float(v) for v in start)
        except (TypeError, ValueError):
            raise ValueError(f"config.start: expected a pose name, 'random' or [x, y, heading_deg], "
                             f"got {start!r}") from None
        pose = Pose2D(x, y, math.radians(h))
        probe = World(self.world.name, self.world.bounds, self.world.walls, {"start": pose},
                      source=f"config.start of world '{self.world.name}'")
        try:
            probe.validate(self.robot_params.radius)
        except WorldFileError as e:
            raise ValueError(str(e)) from None
        return pose

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self._random_world:
            if self._generator_seeds is None:
                floor_rng = self.np_random
            else:                  # a named generator seed, so that train / test worlds can be kept apart
                floor_rng = int(self.np_random.integers(*self._generator_seeds))
            self._set_world(self._generate(floor_rng, params=self._office_params))
        rng = self.np_random if self.noise else None
        self.robot.reset(self._start_pose())
        self.encoders.reset(rng)
        self.gyro.reset(rng)
        self.coverage.reset()
        self._steps = 0
        pose = self.robot.pose
        self._trajectory = [(pose.x, pose.y)]
        scan = self.lidar.scan(pose, rng)
        new_area = self.coverage.update(pose, scan.angles, scan.true_ranges, self.lidar_config.range_max)
        self._last_scan = scan
        obs = {
            "lidar_ranges": scan.ranges,
            "lidar_colors": scan.colors.reshape(-1),
            "encoder_ticks": np.zeros(2, np.int32),
            "gyro": np.zeros(self.gyro.samples_per_step, np.float32),
            "bumper": np.zeros(1, np.int8),
        }
        return obs, self._info(pose, False, new_area, scan)

    def _target_twist(self, action: np.ndarray) -> tuple[float, float]:
        p = self.robot_params
        if self.config["action_mode"] == "velocity":
            return float(action[0]) * p.max_speed, float(action[1]) * p.max_yaw_rate
        return self.robot.wheel_speeds_to_twist(float(action[0]) * p.max_wheel_speed,
                                                float(action[1]) * p.max_wheel_speed)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,):
            raise ValueError(f"action: expected 2 values, got shape {np.shape(action)}")
        if not (math.isfinite(a[0]) and math.isfinite(a[1])):
            raise ValueError(f"action: must be finite, got {a.tolist()}")
        a = np.minimum(np.maximum(a, -1.0), 1.0)        # np.clip's values, without its overhead
        v_target, w_target = self._target_twist(a)
        rng = self.np_random if self.noise else None
        dt = self.control_period / self.substeps
        travel, rates, collision = self.robot.drive(v_target, w_target, dt, self.substeps)
        ticks = self.encoders.step(travel, rng)
        gyro = np.minimum(np.maximum(self.gyro.step(rates[self._gyro_idx], rng), -GYRO_BOUND), GYRO_BOUND)
        pose = self.robot.pose
        scan = self.lidar.scan(pose, rng)
        self._last_scan = scan
        self._trajectory.append((pose.x, pose.y))
        self._steps += 1
        new_area = self.coverage.update(pose, scan.angles, scan.true_ranges, self.lidar_config.range_max)
        reward = new_area - (self.config["collision_penalty"] if collision else 0.0)
        obs = {"lidar_ranges": scan.ranges, "lidar_colors": scan.colors.reshape(-1), "encoder_ticks": ticks,
               "gyro": gyro, "bumper": np.array([collision], np.int8)}
        return obs, float(reward), False, False, self._info(pose, collision, new_area, scan)

    def _info(self, pose: Pose2D, collision: bool, new_area: float, scan) -> dict:
        return {
            "pose": pose.as_array(),
            "collision": bool(collision),
            "new_area": float(new_area),
            "seen_area": self.coverage.seen_area,
            "true_ranges": scan.true_ranges,
        }

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        rc = self.config["render"]
        if self._renderer is None:
            self._renderer = TopDownRenderer(self.world, rc["pixels_per_metre"])
        pose = self.robot.pose
        hits = None
        if self._last_scan is not None:
            r = np.minimum(self._last_scan.true_ranges, self.lidar_config.range_max)
            a = pose.theta + self._last_scan.angles
            hit = np.isfinite(self._last_scan.true_ranges)
            hits = np.stack([pose.x + r * np.cos(a), pose.y + r * np.sin(a)], -1)[hit]
        traj = np.asarray(self._trajectory) if rc["trajectory"] else None
        return self._renderer.draw(pose, self.robot_params.radius, traj, hits, rc["ray_stride"])

    def close(self):
        self._renderer = None
