"""Environmental-structure predictor: the four P-SLAM steps on a tri-state raster.

The prediction of P-SLAM (Chang, Lee, Lu, Hu, IEEE T-RO 2007), on a tri-state map.

Input: a **tri-state int8 raster** ``[row, col]`` (``1`` occupied, ``0`` free, ``-1`` unknown; row
0 = lowest y) and its :class:`~pslam.core.geometry.GridSpec` — independent of how a SLAM grid stores
cells (:func:`~pslam.core.tristate.downsample_tristate` brings a fine SLAM grid to the prediction resolution). Each
:meth:`StructurePredictor.step` call

0. **verifies** the live hypotheses against the map (:meth:`HypothesisLayer.verify`) and drops
   predictions that new observations have cut off from the free space (``prune_disconnected``);
1. **targets**: frontier clusters next to predictable unknown space that no live hypothesis covers
   (:mod:`pslam.agent.prediction.frontier`), chosen by ``target_strategy``, at most ``max_targets``;
2. **local structure** S_f: the ``window_m × window_m`` window of the map at the target (centred
   on it, moved up to ``window_shift · window_m`` towards the unknown space; known cells only) and
   the corners inside it (:mod:`pslam.agent.prediction.features`; lines and corners of the whole
   map are extracted once per call);
3. **search**: registration of the window's corners against every corner of the map gives
   candidate rigid transforms Γ, scored by Ψ (:mod:`pslam.agent.prediction.registration`,
   :mod:`pslam.agent.prediction.similarity`);
4. **hypothesis**: if the best Ψ ≥ ``psi_threshold``, the reference carried onto the window,
   ``C̃ = map ∘ Γ``, fills the predictable unknown cells of the window where it is known, giving
   ``h_k``; ``H_k = {H_{k-1}, h_k}``. With ``confine`` the prediction is limited to the space the
   frontier opens into: the free space (known or predicted) is cut at openings narrower than
   ``door_m`` (erosion into space cores,
   :func:`~pslam.agent.prediction.confinement.confine_to_space`), the space holding the frontier
   is kept, with the predicted-occupied cells up to ``wall_cells`` cells from it (the walls that
   bound it) — so a match of one room does not also paint the corridor or rooms behind the
   reference's doors.
   Otherwise the target gets no prediction and is retried only after ``retry_known_frac`` of its
   window has changed.

Units: ``*_m`` metres, ``*_m2`` square metres, everything else cells; transforms in cell
coordinates of the prediction raster (:class:`~pslam.agent.prediction.registration.RigidTransform`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import cv2
import numpy as np

from pslam.agent.prediction.config import PREDICTION_METHODS, PredictorConfig  # noqa: F401 (re-exported)
from pslam.agent.prediction.confinement import confine_to_space
from pslam.agent.prediction.corridor import continue_corridor, wall_chains
from pslam.agent.prediction.features import MapFeatures, extract_features, extract_lines
from pslam.agent.prediction.frontier import Frontier, find_frontiers, predictable_unknown, select_targets
from pslam.agent.prediction.hypothesis import Hypothesis, HypothesisLayer
from pslam.agent.prediction.outline import gap_barriers, gap_cells
from pslam.agent.prediction.registration import RigidTransform, register, window_centre
from pslam.agent.prediction.similarity import cell_codes, crop_window, known_in_window, sample_transformed
from pslam.agent.prediction.wall_alignment import FineMap, align_walls
from pslam.core.geometry import GridSpec
from pslam.core.tristate import check_tristate


@dataclass
class TargetAttempt:
    """What happened at one target: ``psi`` of the best match (0 if none), ``accepted``,
    ``hypothesis`` id or None, ``reason`` when rejected, ``seconds`` spent, the ``step`` and the
    window's ``predictable`` mask (bool ``(h, w)``; for re-running the search offline)."""

    target: tuple[int, int]
    window: tuple
    psi: float
    accepted: bool
    hypothesis: int | None
    reason: str
    seconds: float
    n_candidates: int = 0
    step: int = 0
    predictable: np.ndarray | None = None


@dataclass
class StepResult:
    """One :meth:`StructurePredictor.step`: new hypotheses, confirmations, retirements, attempts."""

    new: list[Hypothesis]
    confirmed: list[int]
    retired: list[int]
    attempts: list[TargetAttempt]
    seconds: float


class StructurePredictor:
    """The P-SLAM structure predictor with its hypotheses layer, on a fixed raster ``spec``."""

    def __init__(self, spec: GridSpec, config: PredictorConfig | None = None):
        self.spec = spec
        self.config = config = config or PredictorConfig()
        res = spec.resolution
        self.window_cells = max(8, int(round(config.window_m / res)))
        self.reg_config = replace(config.registration,
                                  min_gain=max(1, int(round(config.min_gain_m2 / res ** 2))),
                                  min_shift=config.min_shift_frac * self.window_cells)
        self.min_frontier = max(1, int(round(config.min_frontier_m / res)))
        self.door_cells = int(round(config.door_m / res)) | 1
        self.min_unknown = max(1, int(round(config.min_unknown_m2 / res ** 2)))
        self._feature_params = replace(config.features, use_ends=True) if config.ends_fallback else config.features
        self.layer = HypothesisLayer(spec.shape, config.verification)
        self.attempted = np.zeros(spec.shape, bool)   # predictable cells inside a processed window
        self._memo: dict[tuple[int, int], int] = {}
        self.pruned_cells = 0
        self.features: MapFeatures | None = None
        self._walls = self._codes = None        # per call: the wall mask, cell_codes of the map
        self._barrier = None                    # per call: the outline's gap barriers
        self._chains = None                     # per call: the wall chains of corridor continuation
        self._fine: FineMap | None = None       # per call: the fine map of the observed one
        self.timing = {"calls": 0, "verify": 0.0, "frontiers": 0.0, "features": 0.0, "register": 0.0,
                       "hypothesis": 0.0, "total": 0.0}
        self.attempts: list[TargetAttempt] = []
        self.learned = None                   # the network of method="learned" / "both"
        if config.method != "registration":
            from pslam.agent.prediction.learned import LearnedCompleter
            self.learned = LearnedCompleter(self)

    # ------------------------------------------------------------------ helpers
    def window_at(self, target) -> tuple[int, int, int, int]:
        """The ``(r0, c0, h, w)`` window of side d_s centred on cell ``target`` (row, col)."""
        d = self.window_cells
        return (int(target[0]) - d // 2, int(target[1]) - d // 2, d, d)

    def _wall_mask(self, tri) -> np.ndarray:
        """int8 raster: 1 on occupied cells within one cell of an extracted line segment, else 0."""
        if self._walls is None:
            lines = self.features.lines
            img = np.zeros(tri.shape, np.uint8)
            if len(lines):
                p = np.round(np.concatenate([lines.p0, lines.p1], 1) * 16).astype(np.int32)
                for x0, y0, x1, y1 in p:            # one cv2.line per segment (tens to hundreds)
                    cv2.line(img, (int(x0), int(y0)), (int(x1), int(y1)), 1, 3, cv2.LINE_8, shift=4)
            self._walls = (img.astype(bool) & (tri == 1)).astype(np.int8)
        return self._walls

    def barrier(self, tri) -> np.ndarray:
        """Bool raster: the unobserved gaps between collinear wall pieces of ``tri`` (the building
        outline, :mod:`pslam.agent.prediction.outline`; with ``outline_gap_m`` > 0), once per call."""
        if self._barrier is None:
            c = self.config
            if self.features is None:
                self.features = extract_features(tri == 1, self._feature_params)
            res = self.spec.resolution
            self._barrier = gap_barriers(tri, self.features.lines, c.outline_wall_m / res, c.outline_gap_m / res)
        return self._barrier

    def barrier_window(self, tri, win) -> np.ndarray | None:
        """The :meth:`barrier` cells in window ``win`` (bool ``(h, w)``) for the confinement, or None
        when the outline rule is off (``outline_gap_m`` 0: nothing is computed)."""
        if self.config.outline_gap_m <= 0:
            return None
        return crop_window(self.barrier(tri), win, 0).astype(bool)

    def _gap_walls(self, tri, obs, robot_rc, pred_unknown, step) -> list[Hypothesis]:
        """``gap_walls_m``: the unobserved gaps between collinear wall pieces of ``tri`` predicted
        occupied where ``obs`` is unknown and ``pred_unknown`` holds, one hypothesis per gap (its
        window the gap's bounding box, Ψ 1, the identity transform); those cells count as attempted.
        Lines are extracted in the ``gap_walls_window_m`` square around the robot's cell
        ``robot_rc`` (row, col), so the cost does not grow with the map (a gap is found when its
        second piece is seen, near the robot); on the whole map when ``robot_rc`` is None."""
        t0 = time.perf_counter()
        c, res = self.config, self.spec.resolution
        H, W = tri.shape
        if robot_rc is None:
            r0 = c0 = 0
            crop = tri
        else:
            side = int(round(c.gap_walls_window_m / res))
            r0, c0 = int(robot_rc[0]) - side // 2, int(robot_rc[1]) - side // 2
            crop = crop_window(tri, (r0, c0, side, side))
        new = []
        lines = extract_lines(crop == 1, self._feature_params)
        for r, cc in gap_cells(crop, lines, c.outline_wall_m / res, c.gap_walls_m / res):   # gaps, not cells
            r, cc = r + r0, cc + c0
            ok = (r >= 0) & (r < H) & (cc >= 0) & (cc < W)
            ok[ok] = pred_unknown[r[ok], cc[ok]]
            r, cc = r[ok], cc[ok]
            if not len(r):
                continue
            self.attempted[r, cc] = True
            win = (int(r.min()), int(cc.min()), int(np.ptp(r)) + 1, int(np.ptp(cc)) + 1)
            hyp = self.layer.add(obs, r, cc, np.ones(len(r), np.int8), 1.0, RigidTransform(0.0, 0.0, 0.0), win,
                                 (win[1] + win[3] / 2.0, win[0] + win[2] / 2.0), step, min_cells=1)
            if hyp is not None:
                new.append(hyp)
        self.timing["gap_walls"] = self.timing.get("gap_walls", 0.0) + time.perf_counter() - t0
        return new

    def window_for(self, fr: Frontier, pred_unknown) -> tuple[int, int, int, int]:
        """The target window: centred on the frontier's target cell, then moved towards the
        centroid ``u`` of the predictable unknown cells in it by ``min(|u − target|,
        window_shift · d_s)`` (so the window holds more of the space to predict)."""
        win = self.window_at(fr.target)
        f = self.config.window_shift
        if f <= 0:
            return win
        pw = crop_window(pred_unknown, win, 0)
        rr, cc = np.nonzero(pw)
        if not len(rr):
            return win
        d = np.array([rr.mean() + win[0], cc.mean() + win[1]]) - np.asarray(fr.target, float)
        n = float(np.hypot(*d))
        if n < 1.0:
            return win
        step = d / n * min(n, f * self.window_cells)
        return self.window_at(np.round(np.asarray(fr.target, float) + step).astype(int))

    # ------------------------------------------------------------------ main entry
    def step(self, tri, robot_xy=None, step: int = 0, fine: FineMap | None = None) -> StepResult:
        """Verify the live hypotheses, then try to predict at new targets (module docstring).

        ``robot_xy``: robot position (world metres) for the ``nearest`` strategies; ``step``: the
        scan index, stored in the hypotheses; ``fine``: the fine map ``tri`` was coarsened from,
        for ``align_walls``' hidden-side rule (:func:`~pslam.agent.prediction.wall_alignment.hidden_side_reached`;
        None: hidden-side walls stay).
        """
        t0 = time.perf_counter()
        config = self.config
        self._fine = fine
        tri = check_tristate(tri, "map", self.spec.shape).astype(np.int8, copy=False)
        ta = time.perf_counter()
        confirmed, retired = self.layer.verify(tri, step)
        if config.prune_disconnected:
            self.pruned_cells += self.layer.prune_disconnected(tri, config.wall_cells)
        tb = time.perf_counter()
        self.timing["verify"] += tb - ta
        obs = tri
        if config.chain:                     # predict on the combined map: hypotheses extend hypotheses
            tri = self.layer.view(obs)
        continuing = config.corridor.length_m > 0
        pred_unknown = predictable_unknown(tri, self.min_unknown) & self._open_cells(continuing)
        fronts = find_frontiers(tri, self.min_frontier, pred_unknown, config.include_occupied_frontiers)
        robot_rc = None
        if robot_xy is not None:
            robot_rc = self.spec.world_to_cell(np.asarray(robot_xy, float)[:2])
        targets = select_targets(fronts, len(fronts), config.target_strategy, robot_rc)
        tc = time.perf_counter()
        self.timing["frontiers"] += tc - tb
        new: list[Hypothesis] = []
        if config.gap_walls_m > 0:
            new += self._gap_walls(tri, obs, robot_rc, pred_unknown, step)
            pred_unknown &= self._open_cells(continuing)
        attempts: list[TargetAttempt] = []
        n_tried = 0
        for fr in targets if config.method != "learned" else ():   # loop over frontier clusters
            if n_tried >= config.max_targets:
                break
            win = self.window_for(fr, pred_unknown)
            known_now = known_in_window(tri, win)
            key = (fr.target[0] * 4 // self.window_cells, fr.target[1] * 4 // self.window_cells)
            last = self._memo.get(key)
            if last is not None and abs(known_now - last) < config.retry_known_frac * self.window_cells ** 2:
                continue
            n_tried += 1
            if self.features is None:
                tf0 = time.perf_counter()
                self.features = extract_features(tri == 1, self._feature_params)
                self.timing["features"] += time.perf_counter() - tf0
            att, h = self._predict_target(tri, obs, fr, win, pred_unknown, step)
            if h is None and continuing:
                h = self._continue_corridor(obs, fr, win, pred_unknown & (self.layer.state < 0), step, att)
            att.step = int(step)
            attempts.append(att)
            if h is None:
                self._memo[key] = known_now
            else:
                self._memo.pop(key, None)
                new.append(h)
                pred_unknown &= self._open_cells(continuing)
        if self.learned is not None:         # the network at the same targets, on the cells still unclaimed
            tl = time.perf_counter()
            if continuing:
                pred_unknown &= self.layer.state < 0
            hl, al = self.learned.predict(tri, obs, targets[:config.max_targets], pred_unknown, step)
            new += hl
            attempts += al
            self.timing["learned"] = self.timing.get("learned", 0.0) + time.perf_counter() - tl
        if self.features is not None and config.outline_gap_m > 0 and config.prune_disconnected:
            # the outline as seen now (its lines were extracted for this call's targets): what
            # earlier calls predicted beyond it goes
            self.pruned_cells += self.layer.prune_beyond(obs, self.barrier(tri), config.wall_cells)
        self.features = None
        self._fine = None
        self._chains = None
        self._walls = None
        self._codes = None
        self._barrier = None
        self.attempts.extend(attempts)
        dt = time.perf_counter() - t0
        self.timing["calls"] += 1
        self.timing["total"] += dt
        return StepResult(new, confirmed, retired, attempts, dt)

    def _open_cells(self, continuing: bool) -> np.ndarray:
        """Cells registration may still predict: those no hypothesis holds and, with corridor
        continuation on, those of continuations (they yield: a continued corridor claims cells
        where a later registration would predict its walls)."""
        free = self.layer.state < 0
        return free | self.layer.yielding_mask() if continuing else free

    def _predict_target(self, tri, obs, fr: Frontier, win, pred_unknown,
                        step) -> tuple[TargetAttempt, Hypothesis | None]:
        """One target on map ``tri`` (the observed map ``obs``, or with ``chain`` the combined one)."""
        config = self.config
        t0 = time.perf_counter()
        r0, c0, h, w = win
        corners = self.features.corners
        xy = corners.xy
        inwin = (xy[:, 0] >= c0) & (xy[:, 0] < c0 + w) & (xy[:, 1] >= r0) & (xy[:, 1] < r0 + h)
        if config.ends_fallback and not config.features.use_ends:
            is_end = corners.opening == 0
            inwin &= is_end if not (inwin & ~is_end).any() else ~is_end   # wall ends only without corners
        pw = crop_window(pred_unknown, win, 0)
        # record the cells this window could have predicted (for recall)
        rr, cc = np.nonzero(pw)
        self.attempted[rr + r0, cc + c0] = True
        if not inwin.any():
            return TargetAttempt(fr.target, win, 0.0, False, None, "no corner in window",
                                 time.perf_counter() - t0), None
        if self._codes is None:
            self._codes = cell_codes(tri)
        res = register(tri, win, corners.subset(inwin), corners, pw, self.reg_config, codes=self._codes)
        t1 = time.perf_counter()
        self.timing["register"] += t1 - t0
        if res.transform is None:
            return TargetAttempt(fr.target, win, 0.0, False, None, "no valid match", t1 - t0,
                                 res.n_candidates, predictable=pw), None
        if res.psi < config.psi_threshold:
            return TargetAttempt(fr.target, win, res.psi, False, None, "psi below threshold", t1 - t0,
                                 res.n_candidates, predictable=pw), None
        tf = res.transform
        ref = sample_transformed(tri, win, tf.theta, tf.tx, tf.ty)
        fill = pw & (ref >= 0)
        if config.confine:
            seeds = np.zeros((h, w), bool)
            fc = fr.cells - np.array([r0, c0])
            ok = (fc[:, 0] >= 0) & (fc[:, 0] < h) & (fc[:, 1] >= 0) & (fc[:, 1] < w)
            seeds[fc[ok, 0], fc[ok, 1]] = True
            S = crop_window(tri, win)
            fill = confine_to_space(fill, ref, S == 0, seeds, config.wall_cells, self.door_cells,
                                    self.barrier_window(tri, win))
        if config.walls_only:
            # occupied reference cells off the extracted wall lines (clutter) are not predicted
            wl = sample_transformed(self._wall_mask(tri), win, tf.theta, tf.tx, tf.ty)
            fill &= ~((ref == 1) & (wl != 1))
        ii, jj = np.nonzero(fill)
        vals = ref[ii, jj]
        if config.align_walls:
            res_m = self.spec.resolution
            rr, cc, vals = align_walls(ii + r0, jj + c0, vals, self.features.lines, config.outline_wall_m / res_m,
                                       obs, pred_unknown & (obs < 0), drop_beyond=config.unsupported_walls_m / res_m,
                                       fine=self._fine)
            ii, jj = rr - r0, cc - c0
        hyp = None
        if len(ii) >= self.reg_config.min_gain:
            src = tf.apply(window_centre(win))
            chained = False
            if tri is not obs:         # chain: did the window or the copied reference use predicted cells?
                pm = (tri != obs).astype(np.int8)
                chained = bool(crop_window(pm, win, 0).any()
                               or (sample_transformed(pm, win, tf.theta, tf.tx, tf.ty)[fill] == 1).any())
            hyp = self.layer.add(obs, ii + r0, jj + c0, vals, res.psi, tf, win, src, step,
                                 chained=chained, target=fr.target, frontier_cells=fr.size,
                                 counts=res.counts.tolist(), take_yielding=True)
        t2 = time.perf_counter()
        self.timing["hypothesis"] += t2 - t1
        reason = "accepted" if hyp is not None else "too few cells after confinement"
        return TargetAttempt(fr.target, win, res.psi, hyp is not None, None if hyp is None else hyp.id,
                             reason, t2 - t0, res.n_candidates, predictable=pw), hyp

    def _continue_corridor(self, obs, fr: Frontier, win, pred_unknown, step, att: TargetAttempt):
        """A target registration left without a prediction: continue the corridor whose mouth it
        is (:mod:`pslam.agent.prediction.corridor`; Ψ 0: nothing was registered). Updates ``att``."""
        t0 = time.perf_counter()
        if self._chains is None:
            self._chains = wall_chains(self.features.lines)
        got = continue_corridor(obs, fr.cells, self._chains, pred_unknown, self.config.corridor,
                                self.spec.resolution)
        h = None
        if got is not None and len(got[0]) >= self.reg_config.min_gain:
            r0, c0, hh, ww = win
            h = self.layer.add(obs, got[0], got[1], got[2], 0.0, RigidTransform(0.0, 0.0, 0.0), win,
                               (c0 + ww / 2.0, r0 + hh / 2.0), step, target=fr.target, frontier_cells=fr.size,
                               yields=True)
        if h is not None:
            att.accepted, att.hypothesis, att.reason = True, h.id, "corridor continued"
        self.timing["corridor"] = self.timing.get("corridor", 0.0) + time.perf_counter() - t0
        return h

    # ------------------------------------------------------------------ views
    def view(self, tri) -> np.ndarray:
        """The map with the live predictions filled in (int8 tri-state)."""
        return self.layer.view(check_tristate(tri, "map", self.spec.shape).astype(np.int8, copy=False))

    @property
    def hypotheses(self) -> list[Hypothesis]:
        return self.layer.hypotheses
