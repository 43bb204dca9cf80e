"""A loop-closing back end beside the RBPF: pose graph + submaps + branch-and-bound closures.

The RBPF (:mod:`pslam.agent.slam.rbpf`) is the *local SLAM* (Cartographer's term): it tracks the
laser against its particles' maps, which is accurate over metres but drifts over a long loop. This
back end is the *global SLAM*: after each filter step, :meth:`GraphBackend.add_scan`

1. adds a node for the scan if the filter updated on it (a *keyframe*: every scan on the CARMEN
   logs; every ~0.1 m / 0.05 rad with the simulator's gating; other scans ride on the last node,
   see :meth:`GraphBackend.add_scan`), linked to the previous node by a **sequential edge**: the increment
   of the best particle's *own lineage* (its pose against its parent in the trajectory tree, so a
   switch of the best particle never enters as a jump; with ``lag_nodes`` the node is made that
   many keyframes later, from the lineage of the best particle then), with information from the
   RBPF's measured relative error (sd ``seq_sd_xy + seq_sd_xy_per_m * d`` m, ``seq_sd_theta +
   seq_sd_theta_per_m * d + seq_sd_theta_per_rad * |dtheta|`` rad for a step of ``d`` m);
2. groups nodes into **submaps** (:mod:`pslam.agent.slam.loop_closure`);
3. every ``search_every`` nodes, matches a **query** (the endpoints of the last ``query_travel`` m
   of scans, in the current node's frame) against older submaps that are spatially plausible
   (their extent within the search window of the current graph estimate), by branch and bound with
   the strict acceptance test; an accepted match is refined off the matcher's lattice
   (:mod:`pslam.agent.slam.scan_refinement`; rejected if that fails) and becomes a **loop edge**
   (the submap node nearest to the query -> current node, information from the fit on top of
   sd ``loop_sd_xy`` m / ``loop_sd_theta`` rad);
4. optimises the graph (:mod:`pslam.agent.slam.pose_graph`, Cauchy kernel on loop edges) when new
   loop edges came in, at most every ``optimize_every`` nodes, and drops loop edges left as
   outliers.

**Feedback design.** The particles are not moved: the corrected trajectory is :meth:`trajectory`
(node poses; a new node is placed by composing the latest optimised node with the filter's
increment, so the output is corrected online) and the map is re-rendered from the optimised poses
(:meth:`render_map`). The filter keeps its own (drifted) frame and maps; it only serves increments,
which stay locally accurate. :meth:`finish` replaces the sequential edges by the increments of the
final best particle's smoothed path (one lineage, the filter's best estimate) and re-optimises.

Frames: graph poses are laser poses in the map frame (the odometry frame at the first scan), m / rad.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from pslam.agent.slam.backend_worker import BackendWorker, can_fork
from pslam.agent.slam.closure_search import ClosureSearch
from pslam.agent.slam.loop_closure import (
    LoopClosureConfig,
    build_submap,
    gather_surfels,
    voxel_filter,
)
from pslam.agent.slam.occupancy_grid import GridConfig, MapStore, OccupancyGrid
from pslam.agent.slam.pose_graph import SEQUENTIAL, GraphConfig, PoseGraph
from pslam.agent.slam.scan_refinement import RefineConfig, beam_surfels
from pslam.core.geometry import compose, relative_pose


@dataclass(frozen=True)
class BackendConfig:
    """Back-end parameters (m, rad). The sequential sds follow the RBPF's relative error on the
    CARMEN logs (RPE about 0.024 m and 0.45 deg per metre, inflated 2x so that a true closure is
    never an outlier to the robust kernel), with a floor per node of 5 mm / 1 mrad: the filter's
    error does not grow while the robot stands still, and with a 2 cm / 5 mrad floor the hundreds
    of nodes of a slow start made the graph's beginning so loose that the first closures bent it
    (intel seed 0: ATE 0.222 m, aligned 0.062, against 0.104 / 0.047 with the floor). Loop edges:
    the matcher's pose refined off its lattice with the fit's own information
    (``refine``, :mod:`pslam.agent.slam.scan_refinement`), on top of the isotropic ``loop_sd_xy`` /
    ``loop_sd_theta`` (one grid cell and ~two angular steps of the matcher), anchored at the
    submap node nearest to the query (``nearest_anchor``, :meth:`GraphBackend._add_loop`).

    ``corridor_closures``: an ambiguous match along a corridor becomes a closure across it
    (:meth:`GraphBackend._along_corridor`; ``corridor_ratio``, ``corridor_align_deg``);
    ``corridor_direct``: one whose correction of the estimate is within ``agree_xy`` /
    ``agree_theta`` enters the graph at once, a larger one is held (:meth:`GraphBackend._verify`).
    ``verify_candidates``: a held closure does not end its search; the search's next candidates
    that map the place on another pass (at most ``max_candidates`` in all) are matched too, and
    one that implies the same correction confirms it at once (at the end of a log there may be no
    later query); one that does not is dropped. Two closures agree within ``agree_xy +
    agree_xy_per_m * travel`` m between their nodes (the filter drifts between them: on the
    infinite corridor, noise tool seed 3, two right closures 27 m apart implied corrections
    0.31 m apart; with 0.01/m the return pass closes, revisit p90 62.7 -> 58.7 mm against the
    reference's 56.0; every other log and noise seed 0-4 run, and office seeds 0-4, unchanged)
    and ``agree_theta`` rad.

    ``lag_nodes``: make each node that many keyframes late, its increment read off the best
    particle's lineage then (fixed-lag smoothing of the filter's online increments, which jump
    between lineages); 0, the default, makes it at once. Measured in docs/slam.md ("A lead for the
    next release"): with 40, the simulator's mean ATE over eleven runs fell from 0.0261 to 0.0244 m
    and gen:8 from 0.074 to 0.019, but office seed 1 rose to 0.042 and belgioioso's revisit score
    got worse, so it is off. With a lag, :meth:`GraphBackend.online_poses` holds the estimate when
    the scan entered the graph, ``lag_nodes`` keyframes later, and during a run the graph
    (:meth:`GraphBackend.current_pose`, :meth:`GraphBackend.trajectory`) ends that many keyframes
    back; :meth:`GraphBackend.finish` adds the rest.

    ``refit_rounds``: at the end (:meth:`GraphBackend.finish`), optimise and then refine every loop
    edge again against its submap re-rendered at the optimised poses
    (:meth:`GraphBackend._refit_loops`), this many times, before the last optimisation. 0 on the
    logs (intel's unaligned ATE 0.148 / 0.069 / 0.192 m over seeds 0-2 with one round, against
    0.103 / 0.063 / 0.092); the simulator's :func:`~pslam.eval.runs.sim_backend_config` uses 1.

    ``background``: do the back end's work for each scan (the node, submap bookkeeping, loop-closure
    search, optimisation) in a child process beside the filter
    (:mod:`pslam.agent.slam.backend_worker`; in line where the process cannot fork). The result is
    the same as in line, bit for bit (``tests/eval/test_sim_backend.py``,
    ``tests/agent/slam/test_loop_closure.py``)."""

    closure: LoopClosureConfig = field(default_factory=LoopClosureConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    refine: bool = True
    refinement: RefineConfig = field(default_factory=RefineConfig)
    nearest_anchor: bool = True
    seq_sd_xy: float = 0.005
    seq_sd_xy_per_m: float = 0.03
    seq_sd_theta: float = 0.001
    seq_sd_theta_per_m: float = 0.015
    seq_sd_theta_per_rad: float = 0.03
    loop_sd_xy: float = 0.05
    loop_sd_theta: float = 0.01
    search_every: int = 3
    query_travel: float = 3.0
    query_nodes: int = 20
    query_voxel: float = 0.1
    min_loop_travel: float = 12.0
    settled_travel: float = 20.0
    verify_xy: float = 1.0
    verify_theta: float = 0.05
    verify_nodes: int = 40
    agree_xy: float = 0.3
    agree_xy_per_m: float = 0.01
    agree_theta: float = 0.03
    max_candidates: int = 3
    verify_same_submap: bool = True
    verify_candidates: bool = True
    corridor_closures: bool = True
    corridor_ratio: float = 0.05
    corridor_align_deg: float = 20.0
    corridor_direct: bool = True
    optimize_every: int = 10
    cache_submaps: int = 24
    background: bool = True
    lag_nodes: int = 0
    refit_rounds: int = 0


class GraphBackend(ClosureSearch):
    """Consumes (RBPF after a step, the step's scan); see the module docstring."""

    #: What :meth:`add_scan` keeps in the caller's process (read from the filter).
    _CALLER_FIELDS = ("_worker", "_n_keys", "_key_step", "worker", "_queue", "_arrived_key_step")

    def __init__(self, config: BackendConfig | None = None, grid: GridConfig | None = None):
        self.config = config or BackendConfig()
        self.grid_config = grid or GridConfig()
        self.graph = PoseGraph(self.config.graph)
        self.points: list[np.ndarray] = []
        self.surfels: list[tuple[np.ndarray, np.ndarray]] = []   # per node, sensor frame
        self.scans: list[tuple] = []
        self.timestamps: list[float] = []
        self.travel: list[float] = []
        self.submaps = []
        self._open = 0                       # first node of the submap being filled
        self._since_opt = 0
        self._pending = 0
        self._tentative: list = []           # (node, submap, pose, information, corridor?) held
        self._corridor_loops: set = set()    # (anchor, node) of the loop edges from corridor closures
        self.n_closures = 0
        self.n_rejected = {"score": 0, "ambiguous": 0, "few points": 0, "outlier": 0, "edge": 0,
                           "unverified": 0, "refinement": 0}
        self.n_searches = 0
        self.n_refined = 0
        self.n_refitted = 0                  # loop edges refined again at the end (refit_rounds)
        self.n_corridor = 0
        self.timing = {"search": 0.0, "optimize": 0.0, "other": 0.0}
        self._cached: list = []
        self._key_step = -1                  # filter step of the last node
        self._key_scan: list[int] = []       # scan index of each node
        self._scan_node: list[int] = []      # node of each scan and the scan's offset from it
        self._scan_offset: list[np.ndarray] = []
        self._online: list[np.ndarray] = []  # current_pose() after each scan
        self._n_keys = 0                     # keyframes seen (the worker may not have added them yet)
        self._queue: list = []               # scans not yet sent to the graph (lag_nodes)
        self._arrived_key_step = -1          # filter step of the last keyframe seen
        self._worker = None                  # BackendWorker (config.background), started by add_scan
        self.worker = "in line"              # where the work ran: "in line" or "process"

    # ------------------------------------------------------------------ input
    def add_scan(self, slam, ranges, angles, max_range: float, timestamp: float | None = None,
                 keyframe: bool = True) -> None:
        """Add the scan the filter just processed (call right after ``slam.process``).

        ``keyframe``: whether the filter matched and mapped this scan (``StepInfo.updated``). A
        keyframe becomes a node; any other scan (gated by the filter's ``linear_update`` /
        ``angular_update``: it only followed the odometry) is kept as an offset from the last
        node (the best particle's pose against its own ancestor at that node's step), so that
        :meth:`trajectory` still has a pose for every scan while the graph's node spacing, and
        with it the submaps, queries and sequential information, stays that of the filter's
        updates (every scan on the CARMEN logs; every ~0.1 m in the simulator)."""
        # what is read from the filter is read now; the rest may run in the worker process
        b = slam.best_index
        node = int(slam.nodes[b])
        ts = None if timestamp is None else float(timestamp)
        first = self._n_keys == 0
        if first or keyframe:
            self._n_keys += 1
            step = int(slam.tree.step[node])
            self._queue.append(("node", step, np.array(ranges, np.float64), np.asarray(angles, np.float64),
                                float(max_range), ts))
            self._arrived_key_step = step
        else:      # the offset from the last keyframe that arrived, on the best particle's lineage
            anc = self._lineage(slam, node, self._arrived_key_step)
            self._queue.append(("offset", relative_pose(slam.tree.pose[anc], np.array(slam.poses[b], np.float64)), ts))
        if self._worker is None and self.config.background and first and can_fork():
            self._worker = BackendWorker(self)
            self.worker = "process"
        self._emit(slam, self.config.lag_nodes)

    def _emit(self, slam, lag: int) -> None:
        """Send the pending scans to the graph until at most ``lag`` keyframes wait (the offsets of
        a node that was sent go at once): a node's increment is read off the best particle's
        lineage *now* (its ancestors at the two keyframes' steps), so with a lag it comes from a
        lineage that has mostly merged with the filter's final path."""
        node = int(slam.nodes[slam.best_index])
        waiting = sum(e[0] == "node" for e in self._queue)
        while self._queue and (self._queue[0][0] == "offset" or waiting > lag):
            e = self._queue.pop(0)
            if e[0] == "node":
                waiting -= 1
                at = self._lineage(slam, node, e[1])          # the lineage at this keyframe, then
                pose = np.array(slam.tree.pose[at], np.float64)  # further back to the previous node's
                first = self._key_step < 0
                z = np.zeros(3) if first else relative_pose(
                    slam.tree.pose[self._lineage(slam, at, self._key_step)], pose)
                self._key_step = e[1]
                fn, args = self._add_node, (pose if first else None, z, *e[2:])
            else:
                fn, args = self._add_offset, e[1:]
            if self._worker is None:
                fn(*args)
            else:
                self._worker.submit(fn.__name__, args)

    def _add_offset(self, z, timestamp) -> None:
        """A scan that is not a keyframe: its offset ``z`` from the last node."""
        self.timestamps.append(float(len(self.timestamps) if timestamp is None else timestamp))
        self._scan_node.append(self.graph.n_nodes - 1)
        self._scan_offset.append(z)
        self._online.append(self._current_pose())

    def _add_node(self, pose0, z, r, a, max_range, timestamp) -> None:
        """A keyframe: a node at ``pose0`` (the first) or at the last node composed with the
        filter's increment ``z``; then close a submap, search for closures, optimise, and record
        the online pose. Reads and writes only the back end's own state (never the filter's), so
        it may run beside the filter's next steps."""
        t0 = time.perf_counter()
        c = self.config
        g = self.graph
        self.timestamps.append(float(len(self.timestamps) if timestamp is None else timestamp))
        ok = (r > self.grid_config.min_range) & (r < max_range) & (r < c.closure.max_range) & np.isfinite(r)
        pts = np.stack([r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok])], 1)
        self.points.append(voxel_filter(pts, c.closure.resolution))
        if c.refine:
            sp, sn = beam_surfels(r, a, ok, c.refinement)
            self.surfels.append(gather_surfels(np.zeros((1, 3)), [(sp, sn)], c.closure.resolution))
        self.scans.append((r.astype(np.float32), a, max_range))
        if pose0 is not None:
            g.add_node(pose0)
            self.travel.append(0.0)
        else:
            k = g.add_node(compose(g.poses[-1], z))
            g.add_edge(k - 1, k, z, self._seq_information(z), SEQUENTIAL)
            self.travel.append(self.travel[-1] + float(np.hypot(z[0], z[1])))
        self._key_scan.append(len(self.timestamps) - 1)
        self._scan_node.append(g.n_nodes - 1)
        self._scan_offset.append(np.zeros(3))
        k = g.n_nodes - 1
        self._close_submap_if_due(k)
        self.timing["other"] += time.perf_counter() - t0
        if k % c.search_every == 0:
            t1 = time.perf_counter()
            self._search(k)
            self.timing["search"] += time.perf_counter() - t1
        self._since_opt += 1
        if self._pending and self._since_opt >= c.optimize_every:
            self._optimize()
        self._online.append(self._current_pose())

    def join(self) -> None:
        """Take over the worker process's state once it has done every scan given so far
        (``BackendConfig.background``; ``RuntimeError`` if its work failed). Every public method
        but :meth:`add_scan` calls it first."""
        if self._worker is not None:
            state = self._worker.state()
            for own in self._CALLER_FIELDS:    # kept by the caller, never by the worker
                state.pop(own, None)
            self.__dict__.update(state)

    def close(self) -> None:
        """:meth:`join` and end the worker process (idempotent); the back end works in line from here."""
        if self._worker is not None:
            try:
                self.join()
            finally:
                self._worker.stop()
                self._worker = None

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_worker"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._worker = None

    def online_poses(self) -> np.ndarray:
        """``(N, 3)``: the back end's estimate of each scan's pose as it was right after that scan
        entered the graph (map frame, m / rad): at once, or ``lag_nodes`` keyframes later."""
        self.join()
        return np.asarray(self._online, np.float64).reshape(-1, 3)

    @staticmethod
    def _lineage(slam, node: int, step: int) -> int:
        """The trajectory-tree node of ``node``'s lineage at filter step ``step``: ``node`` itself
        or its latest ancestor not after ``step``."""
        tree = slam.tree
        i = int(node)
        while tree.step[i] > step and tree.parent[i] >= 0:
            i = int(tree.parent[i])
        return i

    def current_pose(self) -> np.ndarray:
        """The back end's estimate of the latest scan's pose (map frame, m / rad). With the worker
        process this waits for it and copies its state over, so a caller that wants the estimate
        after every scan reads :meth:`online_poses` at the end instead."""
        self.join()
        return self._current_pose()

    def _current_pose(self) -> np.ndarray:
        return compose(self.graph.poses[self._scan_node[-1]], self._scan_offset[-1])

    def _seq_information(self, z: np.ndarray) -> np.ndarray:
        c = self.config
        d = float(np.hypot(z[0], z[1]))
        sxy = c.seq_sd_xy + c.seq_sd_xy_per_m * d
        sth = c.seq_sd_theta + c.seq_sd_theta_per_m * d + c.seq_sd_theta_per_rad * abs(float(z[2]))
        return np.diag([1 / sxy ** 2, 1 / sxy ** 2, 1 / sth ** 2])

    def _close_submap_if_due(self, k: int) -> None:
        cc = self.config.closure
        if self.travel[k] - self.travel[self._open] >= cc.submap_travel or k - self._open + 1 >= cc.submap_nodes:
            self.submaps.append(build_submap(self._open, k, self.graph.poses, self.points, cc, self._surfels()))
            self._open = k + 1

    def _surfels(self) -> list | None:
        return self.surfels if self.config.refine else None

    # ------------------------------------------------------------------ optimisation
    def optimize(self) -> dict:
        """Optimise the graph, drop loop edges left as outliers (then re-optimise), re-render
        submaps whose nodes moved against their anchor by more than a cell. Called from outside,
        it ends the worker process first (the back end works in line from here)."""
        self.close()
        return self._optimize()

    def _optimize(self) -> dict:
        t0 = time.perf_counter()
        out = self.graph.optimize()
        bad = self.graph.outliers()
        if len(bad):
            self.n_rejected["outlier"] += len(bad)
            self.graph.remove_edges(bad)
            out = self.graph.optimize()
        P = self.graph.poses
        for i, sm in enumerate(self.submaps):
            rel = relative_pose(P[sm.first], P[sm.first:sm.last + 1])
            if np.max(np.abs(rel[:, :2] - sm.rel[:, :2])) > self.config.closure.resolution:
                sm.drop_tables()
                self.submaps[i] = build_submap(sm.first, sm.last, P, self.points, self.config.closure,
                                               self._surfels())
            else:
                sm.centre = _moved_centre(sm, P)
        self._cached = [s for s in self._cached if s in self.submaps]
        self._pending = 0
        self._since_opt = 0
        self.timing["optimize"] += time.perf_counter() - t0
        return out

    def finish(self, slam) -> None:
        """Re-base the sequential edges (and the non-keyframe scans' offsets) on the final best
        particle's path and re-optimise, with ``refit_rounds`` rounds of optimising and refitting
        the loop edges against the optimised map first (:meth:`_refit_loops`); ends the worker
        process."""
        self._emit(slam, 0)
        self.close()
        _, path = slam.trajectory()
        self.graph.config = replace(self.graph.config, max_iterations=40)
        g = self.graph
        if len(path) != len(self.timestamps):
            raise ValueError(f"the filter's path has {len(path)} poses, the back end {len(self.timestamps)} scans")
        key = np.asarray(self._key_scan, np.int64)
        z = relative_pose(path[key[:-1]], path[key[1:]])
        for e in range(g.n_edges):
            if g._kind[e] == SEQUENTIAL and g._j[e] == g._i[e] + 1:
                g._z[e] = z[g._i[e]]
                g._info[e] = self._seq_information(z[g._i[e]])
        node = np.asarray(self._scan_node, np.int64)
        self._scan_offset = list(relative_pose(path[key[node]], path))
        for _ in range(self.config.refit_rounds):
            self._optimize()
            self._refit_loops(self.graph.poses)
        self._optimize()

    # ------------------------------------------------------------------ output
    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """``(timestamps, poses)`` of every scan (map frame): the optimised node, composed with the
        scan's offset from it for a non-keyframe scan."""
        self.join()
        node = np.asarray(self._scan_node, np.int64)
        off = np.asarray(self._scan_offset, np.float64).reshape(-1, 3)
        return np.asarray(self.timestamps, np.float64), compose(self.graph.poses[node], off)

    def render_map(self) -> OccupancyGrid:
        """An occupancy grid of every keyframe scan (those the filter mapped) integrated at its
        optimised pose."""
        self.join()
        grid = MapStore(self.grid_config).new_grid()
        for pose, (r, a, mr) in zip(self.graph.poses, self.scans):
            grid.integrate_scan(pose, r.astype(np.float64), a, mr)
        return grid

    def stats(self) -> dict:
        self.join()
        return {"nodes": self.graph.n_nodes, "submaps": len(self.submaps), "searches": self.n_searches,
                "closures": self.n_closures, "refined": self.n_refined, "refitted": self.n_refitted,
                "corridor": self.n_corridor,
                "loop_edges": int(len(self.graph.loop_edges())),
                "rejected": dict(self.n_rejected), "worker": self.worker,
                "timing_s": {k: round(v, 3) for k, v in self.timing.items()}}


def _moved_centre(sm, poses) -> np.ndarray:
    """The submap's centre carried along with its anchor node's optimised pose."""
    return compose(poses[sm.first], np.array([sm.mid[0], sm.mid[1], 0.0]))[:2]

