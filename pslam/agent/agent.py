"""The P-SLAM agent: RBPF SLAM fed by encoders + gyro + lidar, plus the structure predictor.

Per control step (:meth:`PSlamAgent.observe`):

1. dead-reckon the odometry pose from the encoder ticks and gyro samples
   (:class:`~pslam.agent.slam.motion_model.EncoderGyroOdometry`);
2. run one RBPF step with that odometry and the scan (:class:`~pslam.agent.slam.rbpf.RBPF`);
3. every ``predict_every`` steps, coarsen the best particle's map to the prediction resolution
   and run the structure predictor on it (:class:`~pslam.agent.prediction.predictor.StructurePredictor`):
   it verifies the live hypotheses and adds new ones (the H(m^(best), x^(best), ...) of Chang et
   al., IEEE T-RO 2007).
   The hypotheses then feed the particle weights through S2
   (:mod:`pslam.agent.prediction.structure_likelihood`; ``s2.weight = 0`` gives back plain RBPF exactly).

The agent is told its start pose (the paper's star); the map frame is then the world frame, so
its maps can be scored cell by cell against a world's ground-truth raster. With ``bounds`` the
grids have a fixed extent (needed for a fixed prediction raster); otherwise they grow.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from pslam.agent.prediction.predictor import PredictorConfig, StructurePredictor, downsample_tristate
from pslam.agent.prediction.structure_likelihood import HypothesisMeasurementModel, S2Config
from pslam.agent.slam.motion_model import EncoderGyroOdometry, WheelParams
from pslam.agent.slam.rbpf import RBPF, RBPFConfig
from pslam.core.geometry import GridSpec


@dataclass(frozen=True)
class AgentConfig:
    """``particles``: RBPF particles. ``rbpf``: filter parameters (``n_particles`` is overridden).
    ``prediction``: run the structure predictor. ``predict_every``: steps between predictor calls.
    ``prediction_factor``: the prediction raster is the SLAM grid coarsened by this integer factor
    (0.05 m × 2 = 0.1 m by default). ``predictor``: its parameters. ``use_gyro``: yaw from the gyro
    rather than from the wheel difference. ``s2``: the hypotheses' sensor model in the
    particle weights (``weight = 0``: plain RBPF). ``trust_bumper``: on a step with the bumper
    pressed, drop the encoders' translation (they over-count while the wheels slip against the
    wall), keep the gyro's rotation and widen the motion prior by ``slip_sd`` m, so that scan
    matching recovers any real sliding along the wall."""

    particles: int = 30
    rbpf: RBPFConfig = field(default_factory=RBPFConfig)
    prediction: bool = True
    predict_every: int = 10
    prediction_factor: int = 2
    predictor: PredictorConfig = field(default_factory=PredictorConfig)
    use_gyro: bool = True
    s2: S2Config = field(default_factory=S2Config)
    trust_bumper: bool = True
    slip_sd: float = 0.1


def odometry_ticks(obs: dict, config: AgentConfig) -> tuple[np.ndarray, float]:
    """``(encoder ticks, extra xy sd in m)`` for the odometry from one observation: on a step with
    the bumper pressed (and ``config.trust_bumper``) the slipping translation is dropped and the turn
    kept (with the gyro on, yaw comes from it), and the motion prior widened by ``slip_sd``."""
    ticks = obs["encoder_ticks"]
    if config.trust_bumper and int(np.asarray(obs.get("bumper", 0)).reshape(-1)[0]):
        half = 0.5 * (float(ticks[1]) - float(ticks[0]))
        return np.array([-half, half]), config.slip_sd
    return ticks, 0.0


def predict_if_due(agent, position_xy) -> bool:
    """Run ``agent``'s structure predictor on its coarse map when ``config.predict_every`` says so
    (making the predictor on the first call or when the coarse grid changed); True when it ran.
    ``agent``: a :class:`PSlamAgent` or :class:`~pslam.agent.known_pose.KnownPoseAgent`."""
    c = agent.config
    if not (c.prediction and agent.steps % max(1, c.predict_every) == 0):
        return False
    coarse, spec = agent.coarse_tri_state()
    if agent.predictor is None or spec != agent._pred_spec:
        agent.predictor = StructurePredictor(spec, c.predictor)
        agent._pred_spec = spec
    agent.last_prediction = agent.predictor.step(coarse, position_xy, agent.steps)
    return True


class PSlamAgent:
    """RBPF SLAM + structure prediction on the simulator's sensor stream (see module docstring).

    Args:
        wheel: wheel geometry of the robot (for the encoders).
        angles: lidar beam angles (rad, CCW from the heading).
        max_range: lidar range_max (m); readings at it are "no return".
        control_period: seconds per step.
        start_pose: the robot's start pose ``(x, y, θ)`` in the world frame.
        bounds: ``(xmin, ymin, xmax, ymax)`` of a fixed map extent, or None to grow.
        rng: the random generator (the env's ``np_random``).
    """

    def __init__(self, wheel: WheelParams, angles, max_range: float, control_period: float,
                 start_pose, bounds=None, config: AgentConfig | None = None,
                 rng: np.random.Generator | None = None, texture: bool = False):
        self.config = c = config or AgentConfig()
        grid_cfg = replace(c.rbpf.grid, bounds=None if bounds is None else tuple(float(b) for b in bounds))
        rbpf_cfg = replace(c.rbpf, n_particles=int(c.particles), grid=grid_cfg)
        self.rbpf = RBPF(rbpf_cfg, rng=rng if rng is not None else np.random.default_rng(0), texture=texture)
        self.odometry = EncoderGyroOdometry(wheel, pose=tuple(start_pose), use_gyro=c.use_gyro)
        self.angles = np.asarray(angles, np.float64)
        self.max_range = float(max_range)
        self.dt = float(control_period)
        self.steps = 0
        self.predictor: StructurePredictor | None = None
        self._pred_spec: GridSpec | None = None
        self._tri_cache = None
        self._combined_cache = None
        self.timing = {"slam": 0.0, "predict": 0.0}
        self.last_prediction = None
        self.s2 = HypothesisMeasurementModel(c.s2)
        if c.prediction and c.s2.weight > 0:
            self.rbpf.weight_hook = self._s2_log_likelihood

    # ------------------------------------------------------------------ stream
    def observe(self, obs: dict):
        """Feed one env observation (``encoder_ticks``, ``gyro``, ``lidar_ranges``, ``lidar_colors``,
        ``bumper``)."""
        t0 = time.perf_counter()
        ticks, slip_sd = odometry_ticks(obs, self.config)
        odom = self.odometry.step(ticks, obs["gyro"], self.dt) if self.steps else self.odometry.pose
        colors = obs.get("lidar_colors")
        if colors is not None:
            colors = np.asarray(colors).reshape(-1, 3)
        info = self.rbpf.process(odom, obs["lidar_ranges"], self.angles, self.max_range,
                                 timestamp=self.steps * self.dt, colors=colors, extra_xy_sd=slip_sd)
        self._tri_cache = None
        self._combined_cache = None
        t1 = time.perf_counter()
        self.timing["slam"] += t1 - t0
        c = self.config
        if predict_if_due(self, self.pose[:2]):
            self._combined_cache = None
            self.timing["predict"] += time.perf_counter() - t1
        if c.prediction and c.s2.weight > 0 and self.predictor is not None:
            # S2 for the next scan: z^u = cells still unknown in the map m_k the next step matches against
            coarse, spec = self.coarse_tri_state()
            if spec == self._pred_spec:
                self.s2.update(self.predictor.layer.state, coarse, spec)
        self.steps += 1
        return info

    def _s2_log_likelihood(self, poses: np.ndarray, points_sensor: np.ndarray) -> np.ndarray:
        """The RBPF's weight hook: ``weight · log S2`` per particle."""
        ll, _ = self.s2.log_likelihood(poses, points_sensor)
        return self.config.s2.weight * ll

    # ------------------------------------------------------------------ estimates and maps
    @property
    def pose(self) -> np.ndarray:
        """Best particle's pose ``(x, y, θ)`` (world frame)."""
        return self.rbpf.best_pose()

    @property
    def odometry_pose(self) -> np.ndarray:
        """Dead-reckoned pose from encoders + gyro alone."""
        return self.odometry.pose.copy()

    def tri_state(self) -> tuple[np.ndarray, GridSpec]:
        """Best particle's map (int8 1/0/-1) at the SLAM resolution and its spec."""
        if self._tri_cache is None:
            grid = self.rbpf.best_map
            self._tri_cache = (grid.tri_state(), grid.spec)
        return self._tri_cache

    def coarse_tri_state(self) -> tuple[np.ndarray, GridSpec]:
        """Best particle's map at the prediction resolution."""
        tri, spec = self.tri_state()
        return downsample_tristate(tri, self.config.prediction_factor, spec)

    def combined(self) -> tuple[np.ndarray, np.ndarray, GridSpec]:
        """``(observed, predicted, spec)`` at the prediction resolution: the coarse observed map
        (int8 1/0/-1) and the predicted states of its unknown cells (int8 1/0, -1 = no prediction).
        Computed once per step; treat the arrays as read-only."""
        if self._combined_cache is not None:
            return self._combined_cache
        observed, spec = self.coarse_tri_state()
        predicted = np.full(observed.shape, -1, np.int8)
        if self.predictor is not None and self._pred_spec == spec:
            view = self.predictor.view(observed)
            unk = observed < 0
            predicted[unk] = view[unk]
        self._combined_cache = (observed, predicted, spec)
        return self._combined_cache
