"""Rao-Blackwellised particle filter for occupancy-grid SLAM (GMapping-style).

Each particle carries a pose, a log weight, its own :class:`~pslam.agent.slam.occupancy_grid.OccupancyGrid`
(copy-on-write tiles on one shared :class:`~pslam.agent.slam.occupancy_grid.MapStore`) and a node in a
trajectory tree (parent pointers, shared by descendants), so the full path of any particle, e.g. the
best one at the end, can be read back.

One step (:meth:`RBPF.process`), given the odometry pose and the scan:

1. **Predict**: each particle's noise-free odometry prediction ``x'`` (its pose composed with the
   odometry increment) and the motion model's covariance ``Sigma_u`` there (the Probabilistic
   Robotics odometry model's ``rot1, trans, rot2`` noise pushed through the motion Jacobian,
   :func:`pslam.agent.slam.motion_model.motion_covariance`); a motion-model sample is drawn too
   (:func:`pslam.agent.slam.motion_model.sample_motion`).
2. **Improved proposal** (Grisetti et al. 2007, ``proposal="improved"``): the target
   ``p(z | x, m) p(x | x', u)`` is maximised by Levenberg-Marquardt on the particle's own map,
   ``scan_weight * sum (1 - F)^2 + (x - x')^T Sigma_u^-1 (x - x')``
   (:mod:`pslam.agent.slam.scan_matching`), and the new pose is drawn from the Gaussian approximation
   ``N(x*, proposal_noise_scale^2 H^-1)`` of the proposal at the optimum (``H`` the Gauss-Newton
   Hessian). The paper finds ``x*`` by scan matching *from* the motion sample and ignores the
   motion term in the optimum; we keep the prior, which matters when odometry is locally better
   than the scan (translation in corridors) and makes the match a proper MAP estimate. If the
   match is poor (few endpoints near obstacles) the motion sample is kept, as GMapping does.
   ``proposal="motion"`` skips matching (plain SIR: motion sample, weighted by the likelihood),
   which needs many more particles.
3. **Weight**: ``log w += likelihood_gain * log p(z | x, m)`` with the likelihood-field model
   (:mod:`pslam.agent.slam.measurement_model`) at the new pose: the usual approximation of the
   improved proposal's normaliser ``eta = int p(z | x, m) p(x | x', u) dx`` by its integrand's
   scan term near the mode (GMapping does the same). ``likelihood_gain`` < 1 (GMapping's
   ``1 / ogain``) tempers the overconfidence of treating neighbouring beams as independent.
4. **Map update**: the scan is integrated into each particle's map at its new pose *before*
   resampling, so duplicated particles share the updated map instead of each copying it.
   Following GMapping's ``linearUpdate`` / ``angularUpdate``, steps 2-4 can be limited to scans
   after the odometry moved ``linear_update`` m or turned ``angular_update`` rad since the last
   processed scan; in between, particles follow the odometry (noise-free increment) and a pose is
   still reported for every scan. Both default to 0 (every scan processed): the subsampled CARMEN
   logs already hold one scan per ~0.7 m / 20 deg (intel), and gating costs accuracy on freiburg.
5. **Resample** when ``Neff = 1 / sum w^2`` drops below ``resample_threshold * N`` (systematic by
   default; weights reset to uniform). Copies share their parent's map tiles and trajectory.

Estimates: :attr:`best_index` (largest weight), :meth:`best_pose`, :meth:`mean_pose` (weighted mean,
circular mean of the heading), :meth:`trajectory` (a particle's full smoothed path).
Every random draw comes from the ``numpy.random.Generator`` built from ``seed`` (or passed in).
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from pslam.agent.slam.measurement_model import LikelihoodField, MeasurementConfig, scan_points
from pslam.agent.slam.motion_model import (
    MotionConfig,
    _relative,
    apply_increment,
    motion_covariance,
    odometry_increment,
    sample_motion,
)
from pslam.agent.slam.occupancy_grid import GridConfig, MapStore, OccupancyGrid, integrate_scan_many
from pslam.agent.slam.proposal import draw_around, perturb
from pslam.agent.slam.resampling import RESAMPLERS, effective_sample_size, normalize_log_weights
from pslam.agent.slam.scan_matching import MatcherConfig, ScanMatcher
from pslam.agent.slam.texture import TextureMap
from pslam.agent.slam.trajectory_tree import TrajectoryTree
from pslam.core.geometry import wrap_angle


@dataclass(frozen=True)
class RBPFConfig:
    """Filter parameters (see the module docstring). Sub-configs: ``grid``, ``motion``,
    ``measurement``, ``matcher``."""

    n_particles: int = 30
    grid: GridConfig = field(default_factory=GridConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    measurement: MeasurementConfig = field(default_factory=MeasurementConfig)
    matcher: MatcherConfig = field(default_factory=MatcherConfig)
    proposal: str = "improved"
    proposal_noise_scale: float = 0.3
    scan_weight: float = 3.0
    min_match_fraction: float = 0.25
    likelihood_gain: float = 0.05
    resample_threshold: float = 0.5
    resampler: str = "systematic"
    linear_update: float = 0.0
    angular_update: float = 0.0
    initial_pose_sd: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: odometry travel (m) between consecutive scans beyond which the increment is not trusted:
    #: the step is a kidnapping (see :meth:`RBPF.process`). The data sets' largest is 1.5 m a scan.
    max_odometry_jump_m: float = 5.0
    #: time constant (s) of the online estimate of a constant-rate drift of the odometry's heading
    #: (a gyro's bias, rad/s): after each processed scan the particles' mean heading correction
    #: (matched minus predicted) over ``tau`` is subtracted from the estimate, which is then removed from
    #: every later odometry heading increment (rate x elapsed timestamp). 0 = off (CARMEN logs:
    #: their heading noise is per-scan, not a rate); the simulator's FOG drifts (``run_sim``).
    heading_bias_tau_s: float = 0.0

    def __post_init__(self):
        if not self.heading_bias_tau_s >= 0:
            raise ValueError(f"heading_bias_tau_s must be >= 0 s, got {self.heading_bias_tau_s}")
        if not self.max_odometry_jump_m > 0:
            raise ValueError(f"max_odometry_jump_m must be > 0 m, got {self.max_odometry_jump_m}")
        if self.n_particles < 1:
            raise ValueError(f"n_particles must be >= 1, got {self.n_particles}")
        if self.proposal not in ("improved", "motion"):
            raise ValueError(f"proposal must be 'improved' or 'motion', got {self.proposal!r}")
        if self.resampler not in RESAMPLERS:
            raise ValueError(f"resampler must be one of {sorted(RESAMPLERS)}, got {self.resampler!r}")
        if not 0 <= self.resample_threshold <= 1:
            raise ValueError("resample_threshold is a fraction of N in [0, 1]")


@dataclass
class StepInfo:
    """What one :meth:`RBPF.process` call did."""

    step: int
    updated: bool
    resampled: bool
    neff: float
    best: int
    match_fraction: float


class RBPF:
    """The filter. ``process`` one (odometry pose, scan) pair at a time; see the module docstring."""

    def __init__(self, config: RBPFConfig | None = None, seed: int | None = 0,
                 rng: np.random.Generator | None = None, texture: bool = False):
        self.config = config or RBPFConfig()
        self.rng = rng if rng is not None else np.random.default_rng(seed)
        self.store = MapStore(self.config.grid)
        self.field_model = LikelihoodField(self.config.measurement)
        self.matcher = ScanMatcher(self.config.matcher, self.config.measurement.z_hit,
                                   self.config.measurement.z_rand)
        n = self.config.n_particles
        self.poses = np.zeros((n, 3))
        self.log_w = np.zeros(n)
        self.grids: list[OccupancyGrid] = []
        self.nodes = np.full(n, -1, np.int64)
        self.tree = TrajectoryTree()
        self.step_count = 0
        self.timestamps: list[float] = []
        self.best_poses: list[np.ndarray] = []
        self.mean_poses: list[np.ndarray] = []
        self.prev_odom = None
        self.last_update_odom = None
        self.n_resamples = 0
        self.n_kidnaps = 0          #: odometry jumps treated as kidnappings (see :meth:`process`)
        self.n_updates = 0
        self.n_searches = 0
        self.texture = TextureMap() if texture else None
        self.timing = {"predict": 0.0, "match": 0.0, "map_update": 0.0, "resample": 0.0}
        #: optional ``f(poses (n, 3), points_sensor (M, 2)) -> (n,)`` extra log-likelihood added to
        #: the weights (scaled by ``likelihood_gain``), e.g. P-SLAM's S2; None = plain RBPF
        self.weight_hook = None
        self.peak_tiles = 0
        #: of the last :meth:`process`: the poses its scan was mapped at (indexed as before any
        #: resampling; None: no scan mapped), and per particle the index it was resampled from (None:
        #: no resampling) — what a consumer needs to update views of a map incrementally
        self.mapped_poses: np.ndarray | None = None
        self.parents: np.ndarray | None = None
        #: estimated heading drift rate of the odometry (rad/s, see ``RBPFConfig.heading_bias_tau_s``)
        self.heading_bias = 0.0
        self._prev_ts = self._update_ts = None

    # ------------------------------------------------------------------ estimates
    @property
    def n(self) -> int:
        return self.config.n_particles

    @property
    def weights(self) -> np.ndarray:
        return normalize_log_weights(self.log_w)

    @property
    def best_index(self) -> int:
        return int(np.argmax(self.log_w))

    def best_pose(self) -> np.ndarray:
        return self.poses[self.best_index].copy()

    def mean_pose(self) -> np.ndarray:
        w = self.weights
        x = float(w @ self.poses[:, 0])
        y = float(w @ self.poses[:, 1])
        th = math.atan2(float(w @ np.sin(self.poses[:, 2])), float(w @ np.cos(self.poses[:, 2])))
        return np.array([x, y, th])

    @property
    def best_map(self) -> OccupancyGrid:
        """The best particle's map. It belongs to the filter (released when the particle dies at a
        resampling): ``copy()`` it to keep it across later steps."""
        return self.grids[self.best_index]

    def neff(self) -> float:
        return effective_sample_size(self.weights)

    def trajectory(self, particle: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(timestamps, poses)`` of one particle's (default: the best's) whole path."""
        i = self.best_index if particle is None else int(particle)
        steps, poses = self.tree.path(self.nodes[i])
        ts = np.asarray(self.timestamps, np.float64)[steps]
        return ts, poses

    def online_trajectory(self, which: str = "best") -> tuple[np.ndarray, np.ndarray]:
        """The estimate as it was at each step (``best`` particle or weighted ``mean``)."""
        p = self.best_poses if which == "best" else self.mean_poses
        return np.asarray(self.timestamps, np.float64), np.array(p).reshape(-1, 3)

    def memory_bytes(self) -> int:
        """Map data in use (tiles) plus tile tables."""
        return self.store.memory_bytes() + sum(g.table.nbytes for g in self.grids)

    def peak_map_bytes(self) -> int:
        """Largest tile data held at the end of any step so far, plus the tile tables."""
        return self.peak_tiles * self.store.tile_bytes + sum(g.table.nbytes for g in self.grids)

    # ------------------------------------------------------------------ the step
    def process(self, odom_pose, ranges, angles, max_range: float, timestamp: float | None = None,
                colors=None, extra_xy_sd: float = 0.0) -> StepInfo:
        """Run one filter step; ``odom_pose`` is the sensor's odometry pose ``(x, y, theta)``.

        ``extra_xy_sd`` (m): extra position uncertainty of this step's odometry, added to the
        motion model in quadrature (e.g. while a bumper reports wheel slip), so that the scan
        match, not the odometry prior, decides where the robot went.

        The first call places every particle at ``odom_pose`` (the map frame is the odometry frame
        at the first scan, so SLAM and a reference that share the start pose need no alignment); it
        must be finite (``ValueError`` otherwise).

        **Odometry jumps** (a kidnapping, or an odometry glitch: a pose that is not finite, or that
        moved more than ``config.max_odometry_jump_m`` since the previous scan) are counted in
        :attr:`n_kidnaps` and warned about once (``RuntimeWarning``); such a step resets the motion
        prior: the new odometry pose becomes the reference for the next increment, the particles
        stay where they are, and the scan is neither matched nor mapped (its pose relative to the
        map is unknown). Moving the particles by the jump instead would fling them, and the map
        grid with them, arbitrarily far (a 1e6 m jump asks for a terabyte grid).
        """
        odom = np.asarray(odom_pose, np.float64).reshape(3)
        ranges = np.asarray(ranges, np.float64)
        angles = np.asarray(angles, np.float64)
        step = self.step_count
        ts = float(step if timestamp is None else timestamp)
        self.mapped_poses = self.parents = None
        if self.prev_odom is None:
            if not np.all(np.isfinite(odom)):
                raise ValueError(f"odometry pose of the first scan is not finite: {odom.tolist()}")
            info = self._first(odom, ranges, angles, max_range, ts)
        elif self._odometry_jump(odom):
            self.last_update_odom = odom
            info = StepInfo(step, False, False, self.neff(), 0, float("nan"))
        else:
            info = self._step(odom, ranges, angles, max_range, float(extra_xy_sd), ts)
        self.prev_odom = odom
        self._prev_ts = ts
        self.timestamps.append(ts)
        self.nodes = self.tree.add(self.poses, self.nodes, step)
        b = self.best_index
        self.best_poses.append(self.poses[b].copy())
        self.mean_poses.append(self.mean_pose())
        if self.texture is not None and colors is not None and info.updated:
            self.texture.add_scan(self.store.spec, self.poses[b], ranges, angles, colors, max_range,
                                  self.config.grid.min_range)
        self.peak_tiles = max(self.peak_tiles, self.store.tiles_in_use)
        if self.tree.n > 50 * self.n + 100000:
            self.nodes = self.tree.compact(self.nodes)
        self.step_count += 1
        info.best = b
        return info

    def _odometry_jump(self, odom) -> bool:
        """Whether ``odom`` is a kidnapping (see :meth:`process`); counts it, warns on the first."""
        prev = self.prev_odom
        moved = math.hypot(odom[0] - prev[0], odom[1] - prev[1]) if np.all(np.isfinite([*odom, *prev])) else math.inf
        if moved <= self.config.max_odometry_jump_m:
            return False
        self.n_kidnaps += 1
        if self.n_kidnaps == 1:
            warnings.warn(f"RBPF step {self.step_count}: odometry jumped {moved:.3g} m (> max_odometry_jump_m "
                          f"{self.config.max_odometry_jump_m:g} m) or is not finite: treated as a kidnapping "
                          f"(motion prior reset, scan not mapped); later jumps are only counted (RBPF.n_kidnaps)",
                          RuntimeWarning, stacklevel=3)
        return True

    def _first(self, odom, ranges, angles, max_range, ts: float) -> StepInfo:
        n = self.n
        self.poses = np.tile(odom, (n, 1))
        sd = np.asarray(self.config.initial_pose_sd, float)
        if np.any(sd > 0):
            self.poses[1:] += self.rng.standard_normal((n - 1, 3)) * sd
            self.poses[:, 2] = wrap_angle(self.poses[:, 2])
        self.log_w = np.zeros(n)
        if np.any(sd > 0):
            self.grids = []
            for i in range(n):
                g = self.store.new_grid()
                g.integrate_scan(self.poses[i], ranges, angles, max_range)
                self.grids.append(g)
        else:
            g = self.store.new_grid()
            g.integrate_scan(odom, ranges, angles, max_range)
            self.grids = [g] + [g.copy() for _ in range(n - 1)]
        self.last_update_odom = odom
        self._update_ts = ts
        self.n_updates += 1
        return StepInfo(0, True, False, float(n), 0, 1.0)

    def _step(self, odom, ranges, angles, max_range, extra_xy_sd: float = 0.0,
              ts: float = 0.0) -> StepInfo:
        """One step after the first: the five steps of the module docstring, in order."""
        step = self.step_count
        drift = self.heading_bias * (ts - self._prev_ts) if self._prev_ts is not None else 0.0
        if not self._scan_due(odom):
            r1, tr, r2 = odometry_increment(self.prev_odom, odom)
            self.poses = apply_increment(self.poses, r1, tr, r2 - drift)
            return StepInfo(step, False, False, self.neff(), 0, float("nan"))
        t_start = time.perf_counter()
        pred, rel, sampled = self._predict(odom, extra_xy_sd, drift, ts)            # 1.
        t0 = time.perf_counter()
        self.timing["predict"] += t0 - t_start
        pts = scan_points(ranges, angles, max_range, self.config.measurement)
        fractions = self._propose(pred, rel, sampled, pts, extra_xy_sd)            # 2.
        self._track_heading_bias(pred, fractions)
        good = self._weight(pts)                                                   # 3.
        if good is not None and self.config.proposal != "improved":
            fractions = good / len(pts)
        t1 = time.perf_counter()
        self._update_maps(ranges, angles, max_range)                               # 4.
        t2 = time.perf_counter()
        self.timing["match"] += t1 - t0
        self.timing["map_update"] += t2 - t1
        self.n_updates += 1
        self.last_update_odom = odom
        self._update_ts = ts
        neff, resampled = self._resample_if_degenerate()                           # 5.
        self.timing["resample"] += time.perf_counter() - t2
        return StepInfo(step, True, resampled, neff, 0, float(np.mean(fractions)))

    def _scan_due(self, odom) -> bool:
        """Whether this scan is processed (GMapping's ``linearUpdate`` / ``angularUpdate``)."""
        lu, au = self.config.linear_update, self.config.angular_update
        if not (lu > 0 or au > 0):
            return True
        ref = self.last_update_odom
        moved = math.hypot(odom[0] - ref[0], odom[1] - ref[1])
        turned = abs(float(wrap_angle(odom[2] - ref[2])))
        return moved >= lu or turned >= au

    def _predict(self, odom, extra_xy_sd: float, drift: float = 0.0,
                 ts: float = 0.0) -> tuple[np.ndarray, tuple, np.ndarray]:
        """Step 1: ``(pred, rel, sampled)``: the noise-free odometry prediction of every particle
        (skipped steps already followed the odometry), the odometry increment since the last
        processed scan (relative pose in that scan's odometry frame) and the motion samples.
        ``drift`` (rad): the estimated heading drift of this step's odometry increment, removed
        (and that of the whole interval since the last processed scan from ``rel``)."""
        n = self.n
        r1, tr, r2 = odometry_increment(self.prev_odom, odom)
        pred = apply_increment(self.poses, r1, tr, r2 - drift)
        rel = _relative(self.last_update_odom, odom)
        if self.heading_bias != 0.0 and self._update_ts is not None:
            rel = (rel[0], rel[1], float(wrap_angle(rel[2] - self.heading_bias * (ts - self._update_ts))))
        noisy = sample_motion(np.zeros((n, 3)), (0.0, 0.0, 0.0), rel, self.config.motion, self.rng)
        sampled = perturb(pred, noisy, np.array(rel))
        if extra_xy_sd > 0:
            sampled[:, :2] += extra_xy_sd * self.rng.standard_normal((n, 2))
        return pred, rel, sampled

    def _propose(self, pred, rel, sampled, pts, extra_xy_sd: float) -> np.ndarray:
        """Step 2: the new poses (:attr:`poses`) from the improved proposal, or the motion samples
        (``proposal="motion"`` or fewer than 3 endpoints). Returns each particle's match fraction
        (zeros when nothing was matched)."""
        config = self.config
        n = self.n
        fractions = np.zeros(n)
        if not (config.proposal == "improved" and len(pts) >= 3):
            self.poses = sampled
            return fractions
        b1, btr, b2 = odometry_increment((0.0, 0.0, 0.0), rel)
        base_poses = pred.copy()
        base_poses[:, 2] = wrap_angle(pred[:, 2] - rel[2])
        cov = motion_covariance(base_poses, b1, btr, b2, config.motion)
        if extra_xy_sd > 0:
            cov[:, :2, :2] += extra_xy_sd ** 2 * np.eye(2)
        info_m = np.linalg.inv(cov)
        z = self.rng.standard_normal((n, 3))
        new = sampled.copy()
        matched = np.zeros(n, bool)
        mposes = np.zeros((n, 3))
        hess = np.tile(np.eye(3), (n, 1, 1))
        for i, m in enumerate(self.matcher.match_many(self.grids, pred, pts, pred, info_m, config.scan_weight)):
            self.n_searches += int(m.searched)
            fractions[i] = m.good_fraction
            if m.good_fraction >= config.min_match_fraction:
                matched[i] = True
                mposes[i] = m.pose
                hess[i] = m.hessian
        if matched.any():
            new[matched] = draw_around(mposes[matched], hess[matched], z[matched], config.proposal_noise_scale)
        self.poses = new
        return fractions

    def _track_heading_bias(self, pred, fractions) -> None:
        """Update :attr:`heading_bias` (rad/s) from this scan's heading corrections: the weighted
        mean over matched particles of (new - predicted) heading, divided by ``heading_bias_tau_s``
        (an exponential average of the residual drift rate with that time constant)."""
        tau = self.config.heading_bias_tau_s
        ok = fractions >= self.config.min_match_fraction
        if not (tau > 0 and ok.any()):
            return
        w = self.weights[ok]
        innov = float(w @ wrap_angle(self.poses[ok, 2] - pred[ok, 2])) / float(w.sum())
        self.heading_bias -= innov / tau      # the scan turned the odometry back by innov

    def _weight(self, pts) -> np.ndarray | None:
        """Step 3: ``log w += likelihood_gain * log p(z | x, m)`` (plus the :attr:`weight_hook`
        term), max-normalised. Returns the number of endpoints near an obstacle per particle, or
        None when the scan has fewer than 3 endpoints (weights unchanged)."""
        if len(pts) < 3:
            return None
        config = self.config
        ll, good = self.field_model.log_likelihood_many(self.grids, self.poses, pts)
        self.log_w += config.likelihood_gain * (ll - ll.max())
        if self.weight_hook is not None:      # P-SLAM's S2 term (pslam.agent.prediction.structure_likelihood)
            hook = np.asarray(self.weight_hook(self.poses, pts), np.float64)
            self.log_w += config.likelihood_gain * (hook - hook.max())
        self.log_w -= self.log_w.max()
        return good

    def _update_maps(self, ranges, angles, max_range) -> None:
        """Step 4: integrate the scan into every particle's map at its new pose, before resampling
        (duplicates then share the updated map)."""
        integrate_scan_many(self.grids, self.poses, ranges, angles, max_range)
        self.mapped_poses = self.poses.copy()

    def _resample_if_degenerate(self) -> tuple[float, bool]:
        """Step 5: resample when ``Neff < resample_threshold * N``; returns ``(Neff, resampled)``."""
        w = self.weights
        neff = effective_sample_size(w)
        if neff < self.config.resample_threshold * self.n:
            self._resample(w)
            return neff, True
        return neff, False

    def _resample(self, w: np.ndarray) -> None:
        idx = RESAMPLERS[self.config.resampler](w, self.rng, self.n)
        old = self.grids
        self.grids = [old[i].copy() for i in idx]
        for g in old:
            g.release()
        self.poses = self.poses[idx].copy()
        self.nodes = self.nodes[idx].copy()
        self.log_w = np.zeros(self.n)
        self.parents = np.asarray(idx)
        self.n_resamples += 1
