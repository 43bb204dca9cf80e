"""Known-pose mapping agent: the P-SLAM agent's maps and predictor without the particle filter.

A fast stand-in for :class:`~pslam.agent.agent.PSlamAgent` when the pose is given (e.g. a
simulator's true pose, to train exploration policies quickly): each :meth:`KnownPoseAgent.observe`
integrates the scan into **one** occupancy grid (:class:`~pslam.agent.slam.occupancy_grid.OccupancyGrid`,
the RBPF's :class:`~pslam.agent.slam.occupancy_grid.GridConfig`, so the map is the same kind a
particle holds) at the pose the caller passes, and every ``predict_every`` steps runs the same
structure predictor (:class:`~pslam.agent.prediction.predictor.StructurePredictor`) on the map
coarsened to the prediction raster, as the P-SLAM agent does on its best particle. The encoders
and gyro are still dead-reckoned (:attr:`KnownPoseAgent.odometry_pose`, with the P-SLAM agent's
bumper rule), so a consumer of the odometry sees the same stream in both agents. The hypotheses'
sensor model S2 is not used (it only weights particles).

It exposes the P-SLAM agent's interface used by the exploration env and the evaluation code:
:attr:`~KnownPoseAgent.pose`, :attr:`~KnownPoseAgent.odometry_pose`, :meth:`~KnownPoseAgent.tri_state`,
:meth:`~KnownPoseAgent.coarse_tri_state`, :meth:`~KnownPoseAgent.combined`,
:attr:`~KnownPoseAgent.predictor`, ``steps``, ``timing``, ``last_prediction``; plus
:meth:`~KnownPoseAgent.changed_region`, what the last step may have changed on the prediction raster.

Incremental views: the grid logs the cells whose tri-state a scan changed
(:class:`~pslam.agent.slam.occupancy_grid.ChangeLog`), so the coarse observed map and the predicted
states of its unknown cells are rebuilt at those cells only, straight from the grid's tiles
(:mod:`pslam.agent.map_views`; when more cells changed than the log holds, in the bounding box of
the robot and the beams' endpoints, which holds every cell a scan can change); after a predictor
call the predicted states are recomputed in full and the box grows to hold every cell whose
prediction changed; the first scan (or a grown grid) recomputes everything. The arrays are the ones
the full recomputation of :class:`~pslam.agent.agent.PSlamAgent` gives (``tests/tasks/test_oracle.py``
checks), and :meth:`KnownPoseAgent.changed_region` hands the box on, so the env can update its
reward and observation rasters there only.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from pslam.agent.agent import AgentConfig, odometry_ticks, predict_if_due
from pslam.agent.map_views import (
    bbox_union,
    changed_box,
    coarse_cells_kernel,
    coarse_full,
    coarse_slices,
    coarse_window_kernel,
    predictions_in_unknown,
    scan_box,
    tristate_lut,
)
from pslam.agent.prediction.predictor import StructurePredictor
from pslam.agent.slam.motion_model import EncoderGyroOdometry, WheelParams
from pslam.agent.slam.occupancy_grid import LOGODDS_SCALE, ChangeLog, MapStore, OccupancyGrid
from pslam.core.geometry import GridSpec


class KnownPoseAgent:
    """Mapping at given poses + structure prediction on the simulator's sensor stream (module docstring).

    Args: as :class:`~pslam.agent.agent.PSlamAgent` (``config.particles``, ``rbpf`` other than its
    ``grid``, ``s2``, ``texture`` are unused; no random draws are made).
    """

    def __init__(self, wheel: WheelParams, angles, max_range: float, control_period: float,
                 start_pose, bounds=None, config: AgentConfig | None = None):
        self.config = c = config or AgentConfig()
        self.grid_config = replace(c.rbpf.grid, bounds=None if bounds is None else tuple(float(b) for b in bounds))
        self.store = MapStore(self.grid_config)
        self.grid: OccupancyGrid = self.store.new_grid()
        self.odometry = EncoderGyroOdometry(wheel, pose=tuple(start_pose), use_gyro=c.use_gyro)
        self.angles = np.asarray(angles, np.float64)
        self._cos, self._sin = np.cos(self.angles), np.sin(self.angles)
        self.max_range = float(max_range)
        self.dt = float(control_period)
        self.steps = 0
        self._pose = np.asarray(start_pose, np.float64).reshape(3).copy()
        self.predictor: StructurePredictor | None = None
        self._pred_spec: GridSpec | None = None
        self.last_prediction = None
        self.timing = {"slam": 0.0, "predict": 0.0}     # "slam": mapping (scan integration + map views)
        self._factor = int(c.prediction_factor)
        self._lut = tristate_lut(int(round(self.grid_config.occupied_logodds * LOGODDS_SCALE)),
                                 int(round(self.grid_config.free_logodds * LOGODDS_SCALE)))
        self._changes = ChangeLog(self._lut)
        self._box = np.zeros(4, np.int64)
        self._version = None             # (store.version, spec) the coarse map was built on
        self._observed: np.ndarray | None = None    # coarse observed map (int8), kept up to date
        self._predicted: np.ndarray | None = None   # predicted states of its unknown cells
        self._spec: GridSpec | None = None
        self._region = None              # what the last step changed on the coarse raster (None: anything)
        self._tri_cache = None
        self._combined_cache = None

    # ------------------------------------------------------------------ stream
    def observe(self, obs: dict, pose) -> None:
        """Feed one env observation (``encoder_ticks``, ``gyro``, ``lidar_ranges``, ``bumper``) and
        the pose ``(x, y, θ)`` (world frame) the scan was taken at."""
        t0 = time.perf_counter()
        c = self.config
        ticks, _ = odometry_ticks(obs, c)                     # no motion prior to widen here
        if self.steps:
            self.odometry.step(ticks, obs["gyro"], self.dt)
        self._pose = np.asarray(pose, np.float64).reshape(3).copy()
        ranges = np.asarray(obs["lidar_ranges"], np.float64)
        self.grid.integrate_scan(self._pose, ranges, self.angles, self.max_range, self._changes)
        self._tri_cache = None
        self._combined_cache = None
        self._update_views(ranges)
        t1 = time.perf_counter()
        self.timing["slam"] += t1 - t0
        if predict_if_due(self, self._pose[:2]):
            spec = self._pred_spec
            predicted = self._full_predicted(self._observed, spec)
            box = changed_box(self._predicted, predicted)
            if box is not None and self._region is not None:
                self._region = bbox_union(self._region, box)
            self._predicted = predicted
            self.timing["predict"] += time.perf_counter() - t1
        self.steps += 1

    # ------------------------------------------------------------------ incremental views
    def _update_views(self, ranges: np.ndarray) -> None:
        spec = self.store.spec
        key = (self.store.version, spec)
        f = self._factor
        if key != self._version or self._observed is None:      # first scan or the grid grew: all of it
            self._observed, self._spec = coarse_full(self.grid, f, self._lut)
            self._predicted = self._full_predicted(self._observed, self._spec)
            self._version = key
            self._region = None
            return
        live = self.predictor is not None and self._pred_spec == self._spec
        state = self.predictor.layer.state if live else self._predicted
        table, pool, shift = self.grid.table, self.store.pool_lo, self.store.shift
        if not self._changes.overflowed:         # the cells whose tri-state changed
            coarse_cells_kernel(table, pool, shift, f, self._lut, self._changes.indices(), spec.width,
                                self._observed, state, self._predicted, live, self._box)
            r0, r1, c0, c1 = (int(v) for v in self._box)
        else:                                    # every cell the scan may have changed
            box = scan_box(self._pose, ranges, self._cos, self._sin, spec, self.grid_config, self.max_range)
            rows, cols = coarse_slices(box, f, self._observed.shape)
            r0, r1, c0, c1 = rows.start, rows.stop, cols.start, cols.stop
            coarse_window_kernel(table, pool, shift, f, self._lut, r0, r1, c0, c1, self._observed, state,
                                 self._predicted, live)
        self._region = (slice(r0, r1), slice(c0, c1))

    def _full_predicted(self, observed: np.ndarray, spec: GridSpec) -> np.ndarray:
        """As :meth:`PSlamAgent.combined`: the live predictions in the unknown cells, -1 elsewhere."""
        return predictions_in_unknown(self.predictor, self._pred_spec, observed, spec)

    def changed_region(self) -> tuple[slice, slice] | None:
        """``(rows, cols)`` slices of the prediction raster outside which the last :meth:`observe`
        changed neither :meth:`combined` array, or None when it may have changed anything (first
        scan, grown grid, a predictor call)."""
        return self._region

    # ------------------------------------------------------------------ estimates and maps
    @property
    def pose(self) -> np.ndarray:
        """The pose the last scan was integrated at ``(x, y, θ)`` (world frame)."""
        return self._pose.copy()

    @property
    def odometry_pose(self) -> np.ndarray:
        """Dead-reckoned pose from encoders + gyro alone."""
        return self.odometry.pose.copy()

    def tri_state(self) -> tuple[np.ndarray, GridSpec]:
        """The map (int8 1/0/-1) at the SLAM resolution and its spec."""
        if self._tri_cache is None:
            self._tri_cache = (self.grid.tri_state(), self.grid.spec)
        return self._tri_cache

    def coarse_tri_state(self) -> tuple[np.ndarray, GridSpec]:
        """The map at the prediction resolution (a copy)."""
        if self._observed is None:
            raise RuntimeError("no scan observed yet")
        return self._observed.copy(), self._spec

    def combined(self) -> tuple[np.ndarray, np.ndarray, GridSpec]:
        """``(observed, predicted, spec)`` at the prediction resolution, as
        :meth:`PSlamAgent.combined` (copies, made once per step; treat them as read-only)."""
        if self._combined_cache is None:
            if self._observed is None:
                raise RuntimeError("no scan observed yet")
            self._combined_cache = (self._observed.copy(), self._predicted.copy(), self._spec)
        return self._combined_cache

    def combined_live(self) -> tuple[np.ndarray, np.ndarray, GridSpec]:
        """:meth:`combined` without the copies: the arrays the next :meth:`observe` updates in place."""
        if self._observed is None:
            raise RuntimeError("no scan observed yet")
        return self._observed, self._predicted, self._spec
