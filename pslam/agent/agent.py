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

Incremental views: the coarse observed map of the best particle and the predicted states of its
unknown cells are kept up to date in the window the step can have changed
(:mod:`pslam.agent.map_views`): the scan boxes of the previous and the new best particle (or the
particle the new best was resampled from), plus, when the best particle changed, the tiles where
the two maps' tile tables differ; a predictor call recomputes the predicted states and widens the
window to every cell whose prediction changed; the first scan (or a grown grid) recomputes
everything. :meth:`PSlamAgent.changed_region` hands the window on (the exploration env updates its
reward and map image there only), and S2 (which depends on the predicted states only) is
updated around the cells whose predicted state changed
(:meth:`~pslam.agent.prediction.structure_likelihood.HypothesisMeasurementModel.update_combined`).
The arrays equal the full recomputation's
(``tests/tasks/test_explore_incremental.py`` checks).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from pslam.agent.map_views import (
    bbox_union,
    changed_box,
    coarse_full,
    coarse_slices,
    coarse_window_kernel,
    fine_union,
    predictions_in_unknown,
    scan_box,
    tile_diff_box,
    tristate_lut,
)
from pslam.agent.prediction.predictor import PredictorConfig, StructurePredictor
from pslam.agent.prediction.structure_likelihood import HypothesisMeasurementModel, S2Config
from pslam.agent.prediction.wall_alignment import FineMap
from pslam.agent.slam.motion_model import EncoderGyroOdometry, WheelParams
from pslam.agent.slam.occupancy_grid import LOGODDS_SCALE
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
    ``agent``: a :class:`PSlamAgent` or :class:`~pslam.agent.known_pose.KnownPoseAgent`. With
    ``align_walls`` on, the predictor also gets the fine map the coarse one was made from
    (:class:`~pslam.agent.prediction.wall_alignment.FineMap`)."""
    c = agent.config
    if not (c.prediction and agent.steps % max(1, c.predict_every) == 0):
        return False
    coarse, spec = agent.coarse_tri_state()
    if agent.predictor is None or spec != agent._pred_spec:
        agent.predictor = StructurePredictor(spec, c.predictor)
        agent._pred_spec = spec
    fine = None
    if c.predictor.align_walls and c.predictor.method != "learned":   # the hidden-side rule reads the fine map
        fine = FineMap(agent.tri_state()[0], int(c.prediction_factor))
    agent.last_prediction = agent.predictor.step(coarse, position_xy, agent.steps, fine)
    return True


#: :attr:`PSlamAgent._s2_dirty` when S2 needs a full rebuild.
ALL = "all"


def _dirty_union(dirty, box):
    """Grow a dirty window (None: clean, :data:`ALL`, or ``(rows, cols)``) by ``box``."""
    if dirty is ALL:
        return ALL
    return box if dirty is None else bbox_union(dirty, box)


class S2WeightHook:
    """The RBPF's weight hook for P-SLAM: ``weight · log S2`` per particle (``f(poses (n, 3),
    points_sensor (M, 2)) -> (n,)``, :attr:`pslam.agent.slam.rbpf.RBPF.weight_hook`)."""

    def __init__(self, s2: HypothesisMeasurementModel, weight: float):
        self.s2, self.weight = s2, float(weight)

    def __call__(self, poses: np.ndarray, points_sensor: np.ndarray) -> np.ndarray:
        ll, _ = self.s2.log_likelihood(poses, points_sensor)
        return self.weight * ll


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
        self._cos, self._sin = np.cos(self.angles), np.sin(self.angles)
        self._factor = int(c.prediction_factor)
        g = rbpf_cfg.grid
        self._lut = tristate_lut(int(round(g.occupied_logodds * LOGODDS_SCALE)),
                                 int(round(g.free_logodds * LOGODDS_SCALE)))
        self._version = None             # (store.version, spec) the coarse map was built on
        self._observed: np.ndarray | None = None    # coarse observed map of the best particle
        self._predicted: np.ndarray | None = None   # predicted states of its unknown cells
        self._spec: GridSpec | None = None
        self._region = None              # what the last step changed on the coarse raster (None: anything)
        self._s2_dirty = ALL             # where the predicted states changed since S2's last update
        if c.prediction and c.s2.weight > 0:
            # a hook on the S2 model, not a bound method: an agent the filter pointed back to would be
            # a reference cycle, freed only by the cycle collector (dead agents piled up, each with
            # its tile pool: +120 MB over 12 episodes of benchmarks/soak.py)
            self.rbpf.weight_hook = S2WeightHook(self.s2, c.s2.weight)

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
        rb = self.rbpf
        prev = None
        if rb.grids and self._observed is not None:
            j = rb.best_index
            prev = (j, rb.grids[j].table)            # the scans update this array in place
        info = rb.process(odom, obs["lidar_ranges"], self.angles, self.max_range,
                          timestamp=self.steps * self.dt, colors=colors, extra_xy_sd=slip_sd)
        self._tri_cache = None
        self._combined_cache = None
        self._update_views(prev, np.asarray(obs["lidar_ranges"], np.float64))
        t1 = time.perf_counter()
        self.timing["slam"] += t1 - t0
        c = self.config
        if predict_if_due(self, self.pose[:2]):
            predicted = self._full_predicted(self._observed, self._spec)
            box = changed_box(self._predicted, predicted)
            if box is not None:
                self._s2_dirty = _dirty_union(self._s2_dirty, box)
                if self._region is not None:
                    self._region = bbox_union(self._region, box)
            self._predicted = predicted
            self._combined_cache = None
            self.timing["predict"] += time.perf_counter() - t1
        if c.prediction and c.s2.weight > 0 and self.predictor is not None and self._s2_dirty is not None:
            # S2 for the next scan: z^u = cells still unknown in the map m_k the next step matches against
            if self._spec == self._pred_spec:
                dirty = self._s2_dirty
                self.s2.update_combined(self._predicted, self._spec, region=None if dirty is ALL else dirty)
                self._s2_dirty = None
        self.steps += 1
        return info

    # ------------------------------------------------------------------ incremental views
    def _update_views(self, prev, ranges: np.ndarray) -> None:
        """Bring the coarse maps up to date after a filter step (module docstring). ``prev``:
        ``(index, tile table)`` of the best particle before the step, None on the first."""
        rb = self.rbpf
        store = rb.store
        spec = store.spec
        key = (store.version, spec)
        f = self._factor
        if prev is None or key != self._version or self._observed is None:   # all of it
            self._observed, self._spec = coarse_full(rb.best_map, f, self._lut)
            self._predicted = self._full_predicted(self._observed, self._spec)
            self._version = key
            self._region = None
            self._s2_dirty = ALL
            return
        j, table_j = prev
        i = rb.best_index
        k = i if rb.parents is None else int(rb.parents[i])     # the new best's particle before resampling
        box = None
        if rb.mapped_poses is not None:
            for p in {j, k}:
                box = fine_union(box, scan_box(rb.mapped_poses[p], ranges, self._cos, self._sin, spec,
                                               rb.config.grid, self.max_range))
        grid = rb.grids[i]
        if k != j:      # another particle's map: it differs from the old one where the tables do
            box = fine_union(box, tile_diff_box(grid.table, table_j, store.tile_size))
        if box is None:
            self._region = (slice(0, 0), slice(0, 0))
            return
        rows, cols = coarse_slices(box, f, self._observed.shape)
        live = self.predictor is not None and self._pred_spec == self._spec
        state = self.predictor.layer.state if live else self._predicted
        changed = coarse_window_kernel(grid.table, store.pool_lo, store.shift, f, self._lut, rows.start,
                                       rows.stop, cols.start, cols.stop, self._observed, state,
                                       self._predicted, live)
        if changed:
            self._s2_dirty = _dirty_union(self._s2_dirty, (rows, cols))
        self._region = (rows, cols)

    def _full_predicted(self, observed: np.ndarray, spec: GridSpec) -> np.ndarray:
        """The live predictions in the unknown cells of ``observed``, -1 elsewhere."""
        return predictions_in_unknown(self.predictor, self._pred_spec, observed, spec)

    def changed_region(self) -> tuple[slice, slice] | None:
        """``(rows, cols)`` slices of the prediction raster outside which the last :meth:`observe`
        changed neither :meth:`combined` array (a predictor call's changes included), or None when
        it may have changed anything (first scan, grown grid)."""
        return self._region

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
        """Best particle's map at the prediction resolution (a copy)."""
        if self._observed is None:
            raise RuntimeError("no scan observed yet")
        return self._observed.copy(), self._spec

    def combined(self) -> tuple[np.ndarray, np.ndarray, GridSpec]:
        """``(observed, predicted, spec)`` at the prediction resolution: the coarse observed map
        (int8 1/0/-1) and the predicted states of its unknown cells (int8 1/0, -1 = no prediction).
        Copies, made once per step; treat the arrays as read-only."""
        if self._combined_cache is None:
            observed, predicted, spec = self.combined_live()
            self._combined_cache = (observed.copy(), predicted.copy(), spec)
        return self._combined_cache

    def combined_live(self) -> tuple[np.ndarray, np.ndarray, GridSpec]:
        """:meth:`combined` without the copies: the arrays the next :meth:`observe` updates in place."""
        if self._observed is None:
            raise RuntimeError("no scan observed yet")
        return self._observed, self._predicted, self._spec
