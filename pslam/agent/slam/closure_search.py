"""Loop-closure search for the pose-graph back end (:class:`ClosureSearch`, a base of
:class:`~pslam.agent.slam.graph_backend.GraphBackend`): step 3 of that module's docstring.

For node ``k`` (every ``search_every`` nodes) the query (:meth:`ClosureSearch._query`: the last
``query_travel`` m of scans in node ``k``'s frame) is matched against at most ``max_candidates``
older submaps within the search window (:meth:`ClosureSearch._window`), nearest first, by branch and
bound (:func:`~pslam.agent.slam.loop_closure.match`); an accepted match is refined off the lattice
(:func:`~pslam.agent.slam.scan_refinement.refine`), an ambiguous one along a plain corridor becomes
a closure across it (:meth:`ClosureSearch._along_corridor`). A closure that moves the estimate by
little enters the graph as a loop edge at once (:meth:`ClosureSearch._add_loop`), a larger one is
held until another one implies the same correction (:meth:`ClosureSearch._verify`).

The methods read and write the back end's state (``config``, ``graph``, ``travel``, ``submaps``,
the counters and the held closures), which :class:`~pslam.agent.slam.graph_backend.GraphBackend`
owns; frames and units as there (map frame, m / rad; a submap's poses in its first node's frame).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from pslam.agent.slam.loop_closure import build_submap, gather_surfels, match, transform, voxel_filter
from pslam.agent.slam.pose_graph import LOOP
from pslam.agent.slam.scan_refinement import refine
from pslam.core.geometry import compose, relative_pose


class ClosureSearch:
    """The loop-closure search of :class:`~pslam.agent.slam.graph_backend.GraphBackend` (module
    docstring); not used on its own."""

    def _windows(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Search half-widths (m, rad), one per submap, from the travel over which node ``k``'s pose
        may have drifted from the submap's (:meth:`_drift_travel`)."""
        cc = self.config.closure
        d = self._drift_travel(k)
        wxy = np.minimum(cc.window_xy_max, cc.window_xy_min + cc.drift_xy * d)
        wth = np.minimum(cc.window_theta_max, cc.window_theta_min + cc.drift_theta * d)
        return wxy, wth

    def _drift_travel(self, k: int) -> np.ndarray:
        """Per submap, the travel (m) along the graph between it and node ``k``: along the path, or
        through loop edges, each of which counts ``settled_travel`` (an optimised closure holds its
        two ends together to about the drift of that much travel), plus the travel from the
        edge's ends on. A closure therefore narrows the window of the submaps near the place it
        closed, and not of every submap: a short loop closed on the way back along a corridor
        says nothing about the drift against the corridor's first pass, hundreds of metres back
        (the infinite corridor with the noise tool's seed 2: counted from the last closure, the
        window against the first pass fell from 8 to 1.6 m after a closure to a submap 25 m back,
        where the travel along the path gives the 12 m cap, and the return pass, 10-18 m off, was
        never closed). Shortest paths by Dijkstra over the loop edges' end points, in travel."""
        t = np.asarray(self.travel)
        firsts = t[[sm.first for sm in self.submaps]]
        lasts = t[[sm.last for sm in self.submaps]]
        direct = t[k] - lasts
        g = self.graph
        ids = g.loop_edges()
        if not len(ids):
            return direct
        a, b = t[np.asarray(g._i)[ids]], t[np.asarray(g._j)[ids]]
        pts = np.unique(np.concatenate([a, b, t[k:k + 1]]))
        n = len(pts)
        ia, ib = np.searchsorted(pts, a), np.searchsorted(pts, b)
        lo, hi = np.minimum(ia, ib), np.maximum(ia, ib)
        loop = lo != hi
        rows = np.concatenate([np.arange(n - 1), lo[loop]])
        cols = np.concatenate([np.arange(1, n), hi[loop]])
        w = np.concatenate([np.diff(pts), np.full(int(loop.sum()), max(self.config.settled_travel, 1e-6))])
        order = np.lexsort((w, cols, rows))                 # one edge per pair: the shortest
        rows, cols, w = rows[order], cols[order], w[order]
        first = np.ones(len(rows), bool)
        first[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
        graph = csr_matrix((w[first], (rows[first], cols[first])), shape=(n, n))
        dist = dijkstra(graph, directed=False, indices=int(np.searchsorted(pts, t[k])))
        gap = np.maximum(0.0, np.maximum(firsts[:, None] - pts[None, :], pts[None, :] - lasts[:, None]))
        return np.minimum(direct, (dist[None, :] + gap).min(1))

    def query_first(self, k: int) -> int:
        """The first node of node ``k``'s query: the last ``query_travel`` m, at most ``query_nodes``."""
        c = self.config
        first = k
        while first > 0 and k - first < c.query_nodes and self.travel[k] - self.travel[first - 1] <= c.query_travel:
            first -= 1
        return first

    def _query(self, k: int) -> tuple[np.ndarray, tuple | None]:
        """Endpoints of the last ``query_travel`` m of nodes, in node k's frame, and (with
        ``refine``) the same nodes' surfels ``(points, normals)``."""
        c = self.config
        first = self.query_first(k)
        P = self.graph.poses
        rel = relative_pose(P[k], P[first:k + 1])
        pts = np.concatenate([transform(rel[i - first], self.points[i]) for i in range(first, k + 1)])
        surf = None
        if c.refine:
            surf = gather_surfels(rel, self.surfels[first:k + 1], c.closure.resolution)
        return voxel_filter(pts, c.query_voxel), surf

    def _search(self, k: int) -> None:
        c, cc = self.config, self.config.closure
        if not self.submaps:
            return
        P = self.graph.poses
        cands = []
        windows = zip(*self._windows(k))
        for sm, (wxy, wth) in zip(self.submaps, windows):
            if self.travel[k] - self.travel[sm.last] < c.min_loop_travel:
                continue
            dist = float(np.hypot(*(sm.centre - P[k, :2])))
            if dist < sm.radius + wxy:
                cands.append((dist, sm, float(wxy), float(wth)))
        if not cands:
            return
        cands.sort(key=lambda t: t[0])
        q, surf = self._query(k)
        held = None                          # the submap of a closure this search held
        for _, sm, wxy, wth in cands[:c.max_candidates]:
            if held is not None and not self._apart(held, sm):
                continue
            self.n_searches += 1
            guess = relative_pose(P[sm.first], P[k])
            r = match(sm, q, guess, wxy, wth, cc)
            self._touch(sm)
            if r.edge:           # the best pose is on the window's edge: the peak may lie beyond
                r = match(sm, q, guess, 2 * wxy, 2 * wth, cc)
                if r.edge:
                    self.n_rejected["edge"] += 1
                    continue
            if not r.accepted and r.reason == "ambiguous" and c.corridor_closures:
                pose, info = self._along_corridor(sm, surf, r, guess)
                if pose is None:
                    self.n_rejected["ambiguous"] += 1
                    continue
                self.n_corridor += 1
            elif not r.accepted:
                self.n_rejected[r.reason] += 1
                continue
            else:
                pose, info = self._refined(sm, surf, r.pose)
            if pose is None:
                self.n_rejected["refinement"] += 1
                continue
            shift = relative_pose(guess, pose)
            xy, th = np.hypot(shift[0], shift[1]), abs(shift[2])
            if r.accepted:
                direct = xy <= c.verify_xy and th <= c.verify_theta
            else:      # a corridor closure: at once only where it agrees with the estimate
                direct = c.corridor_direct and xy <= c.agree_xy and th <= c.agree_theta
            if held is None and direct:
                self._add_loop(k, sm, pose, info, corridor=not r.accepted)
                break
            if self._verify(k, sm, pose, info, corridor=not r.accepted, hold=held is None) \
                    or not c.verify_candidates:
                break
            if held is None:
                held = sm

    def _loop_floor(self) -> np.ndarray:
        """The isotropic information every loop edge has on top of its fit's (``loop_sd_xy`` /
        ``loop_sd_theta``)."""
        c = self.config
        return np.diag([1 / c.loop_sd_xy ** 2, 1 / c.loop_sd_xy ** 2, 1 / c.loop_sd_theta ** 2])

    def _refined(self, sm, surf, pose) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The matcher's ``pose`` refined off its lattice (:mod:`pslam.agent.slam.scan_refinement`)
        with the information of the fit (``(None, None)``: the refinement failed, the closure is
        rejected), or without ``refine`` as it is with the isotropic loop information."""
        c = self.config
        iso = self._loop_floor()
        if not c.refine or sm.surfels is None:
            return pose, iso
        rf = refine(sm.surfels, surf[0], surf[1], pose, c.refinement)
        if rf.pose is None:
            return None, None
        self.n_refined += 1
        return rf.pose, rf.information(c.refinement, iso)

    def _along_corridor(self, sm, surf, r, guess) -> tuple[np.ndarray | None, np.ndarray | None]:
        """An ambiguous match in a corridor: ``(pose, information)`` that constrain only what the
        corridor fixes, or ``(None, None)``. The refinement's fit must be degenerate (the smallest
        eigenvalue of its translation block under ``corridor_ratio`` of the largest) along the line
        from the best to the second peak (within ``corridor_align_deg``); then the pose keeps the
        guess's position along that axis and the information along it is removed (in the edge's
        frame), so the closure fixes the heading and the position across the corridor only; the
        fit may slide along the axis, not across it, beyond the refinement's cell. A closure whose
        correction (across the axis and in heading: along it the guess is kept) is within
        ``agree_xy`` / ``agree_theta`` of the estimate enters at once (``corridor_direct``), as
        a regular closure within ``verify_xy`` / ``verify_theta`` does; a larger one is held
        (:meth:`_verify`) until a regular closure implies the same correction, and two corridor
        closures do not confirm each other. Infinite corridor, seeds 0 / 1 / 2, aligned ATE m and
        revisit p90 mm (the reference 56.0): 0.354 / 0.633 / 1.073 and 59.0 / 57.7 / 83.9 without
        corridor closures, 0.364 / 0.663 / 0.883 and 57.3 / 56.6 / 79.4 all held, 0.320 / 0.616 /
        1.004 and 54.6 / 57.1 / 56.8 with ``corridor_direct`` (docs/slam.md). All entered at once,
        or confirmed by each other, they bent it (1.76 / 2.16 m at seeds 1 / 2)."""
        c = self.config
        if r.second_pose is None or not c.refine or sm.surfels is None:
            return None, None
        d = r.second_pose[:2] - r.pose[:2]
        n = float(np.hypot(d[0], d[1]))
        if n < 1e-9:
            return None, None
        rf = refine(sm.surfels, surf[0], surf[1], r.pose, c.refinement)
        if rf.fitted is None:
            return None, None
        w, v = np.linalg.eigh(rf.H[:2, :2])
        axis = v[:, 0]
        if w[0] > c.corridor_ratio * w[1] or abs(float(axis @ d)) / n < np.cos(np.radians(c.corridor_align_deg)):
            return None, None
        shift = rf.fitted - r.pose                  # only the part the corridor fixes must stay in the cell
        across = shift[:2] - float(shift[:2] @ axis) * axis
        if np.hypot(*across) > c.refinement.max_shift_xy or abs(shift[2]) > c.refinement.max_shift_theta:
            return None, None
        pose = rf.fitted.copy()
        pose[:2] += float((np.asarray(guess[:2]) - pose[:2]) @ axis) * axis
        info = rf.information(c.refinement, self._loop_floor())
        cth, sth = np.cos(pose[2]), np.sin(pose[2])
        u = np.array([cth * axis[0] + sth * axis[1], -sth * axis[0] + cth * axis[1], 0.0])   # edge frame
        P = np.eye(3) - np.outer(u, u)
        self.n_refined += 1
        return pose, P @ info @ P

    def _add_loop(self, k: int, sm, pose_in_submap, info, corridor: bool = False) -> None:
        """A loop edge to node ``k`` from the submap node nearest to it (``nearest_anchor``) or from
        the submap's anchor: ``pose_in_submap`` re-expressed against that node's pose in the
        submap as it was built, so that an error of the submap's own shape (a heading error
        between its first and last nodes) does not reach the edge through a lever arm of metres.
        The information is for the error in node ``k``'s frame and does not change. ``corridor``:
        a corridor closure (:meth:`_along_corridor`), recorded so that :meth:`_refit_loops` leaves it."""
        a, z = sm.first, pose_in_submap
        if self.config.nearest_anchor:
            n = int(np.argmin(np.hypot(sm.rel[:, 0] - z[0], sm.rel[:, 1] - z[1])))
            a, z = sm.first + n, relative_pose(sm.rel[n], z)
        self.graph.add_edge(a, k, z, info, LOOP)
        if corridor:
            self._corridor_loops.add((a, k))
        self.n_closures += 1
        self._pending += 1

    def _verify(self, k: int, sm, pose_in_submap, info, corridor: bool = False, hold: bool = True) -> bool:
        """A closure that moves the estimate by more than ``verify_xy`` / ``verify_theta`` is held
        until a second one within ``verify_nodes`` nodes implies the same correction of the map
        frame (``agree_xy`` m / ``agree_theta`` rad at the current pose); then both enter the
        graph. The held closure's corrected pose is carried on to node ``k`` by the graph's
        *current* relative pose: closures entered in between may have moved both nodes (a
        correction stored when the closure was held made two right closures of the infinite
        corridor's return pass disagree by 10 m after a local closure in between, noise tool
        seed 2). The second one is to another submap, or (``verify_same_submap``) to the same
        submap from a query that shares no node with the first one's: on a long corridor the robot
        passes one old submap at a time, and the previous rule held every closure to it (infinite
        corridor, 30 particles, aligned ATE over seeds 0 / 1 / 2: 0.378 / 1.645 / 0.841 m under
        that rule, 0.354 / 0.633 / 1.073 with this one; intel, edmonton and office seeds 0-2
        unchanged, freiburg-079 seed 0 0.076 -> 0.077, belgioioso seed 1 0.099 -> 0.110). The
        second one may come from the same search, to a submap of another pass
        (``verify_candidates``, :meth:`_apart`); such a closure only confirms (``hold=False``: it
        is not held itself). Returns whether the closure entered the graph."""
        c = self.config
        P = self.graph.poses
        corrected = compose(P[sm.first], pose_in_submap)
        self._tentative = [t for t in self._tentative if k - t[0] <= c.verify_nodes]
        first = self.query_first(k)
        for t in self._tentative:
            if t[1] is sm and (not c.verify_same_submap or t[0] >= first):
                continue
            if corridor and t[4]:                  # two corridor closures do not confirm each other
                continue
            # the held closure's corrected pose carried on to node k along the graph as it is now
            a = compose(compose(P[t[1].first], t[2]), relative_pose(P[t[0]], P[k]))
            d = relative_pose(a, corrected)
            tol = c.agree_xy + c.agree_xy_per_m * abs(self.travel[k] - self.travel[t[0]])
            if np.hypot(d[0], d[1]) <= tol and abs(d[2]) <= c.agree_theta:
                self._add_loop(t[0], t[1], t[2], t[3], corridor=t[4])
                self._add_loop(k, sm, pose_in_submap, info, corridor=corridor)
                self._tentative = []
                return True
        if hold:
            self._tentative.append((k, sm, pose_in_submap, info, corridor))
        self.n_rejected["unverified"] += 1
        return False

    def _apart(self, a, b) -> bool:
        """Whether submaps ``a`` and ``b`` are at least ``min_loop_travel`` of travel apart
        (maps of the place from two passes; neighbours on one pass are one map, and a query that
        fits one of them wrongly fits the other the same way)."""
        t = self.travel
        return max(t[a.first] - t[b.last], t[b.first] - t[a.last]) >= self.config.min_loop_travel

    def _touch(self, sm) -> None:
        """Keep at most ``cache_submaps`` rendered submap grids (least recently used dropped)."""
        if sm in self._cached:
            self._cached.remove(sm)
        self._cached.append(sm)
        while len(self._cached) > self.config.cache_submaps:
            self._cached.pop(0).drop_tables()

    def _refit_loops(self, poses: np.ndarray) -> int:
        """Refine every loop edge again (:func:`~pslam.agent.slam.scan_refinement.refine`, from the
        edge's own pose, so within ``max_shift_xy`` / ``max_shift_theta`` of it) against its
        submap re-rendered at ``poses`` (one per node, map frame), with its query rebuilt there
        too, and give it the new fit's information (``BackendConfig.refit_rounds``: the optimised
        poses, once the graph is optimised at the end). A submap's many closures were all made
        against the submap as the filter's online increments drew it, so they share its
        distortion; against the optimised map they no longer do. An edge whose refinement fails,
        and a corridor closure's (its information has no component along the corridor), stay as
        they are. Returns how many edges were refitted."""
        c, g = self.config, self.graph
        if not c.refine or not self.submaps:
            return 0
        firsts = np.array([sm.first for sm in self.submaps], np.int64)
        rebuilt: dict = {}
        floor = self._loop_floor()
        done = 0
        for e in range(g.n_edges):
            a, k = g._i[e], g._j[e]
            if g._kind[e] != LOOP or (a, k) in self._corridor_loops:
                continue
            i = int(np.searchsorted(firsts, a, side="right")) - 1
            if i < 0 or a > self.submaps[i].last:
                continue
            if i not in rebuilt:
                old = self.submaps[i]
                rebuilt[i] = build_submap(old.first, old.last, poses, self.points, c.closure, self.surfels)
            sm = rebuilt[i]
            first = self.query_first(k)
            qp, qn = gather_surfels(relative_pose(poses[k], poses[first:k + 1]), self.surfels[first:k + 1],
                                    c.closure.resolution)
            n = a - sm.first
            rf = refine(sm.surfels, qp, qn, compose(sm.rel[n], g._z[e]), c.refinement)
            if rf.pose is None:
                continue
            g._z[e] = relative_pose(sm.rel[n], rf.pose)
            g._info[e] = rf.information(c.refinement, floor)
            done += 1
        self.n_refitted += done
        return done
