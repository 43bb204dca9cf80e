"""Path planning on an occupancy raster: obstacle inflation, Dijkstra distance fields, paths,
and a pure-pursuit path follower producing the environment's actions.

The planner works on a tri-state raster (int8: 1 occupied, 0 free, -1 unknown) with its
:class:`~pslam.core.geometry.GridSpec`. Cells closer than the robot radius (plus a margin) to an
occupied cell are blocked (``cv2.distanceTransform``); unknown cells are traversable or not
(``unknown_cost``). A numba Dijkstra from the robot's cell gives the travel distance (metres) to
every cell over the 8-connected grid, with an extra cost near obstacles so that paths keep to the
middle of corridors; a path to any cell is the steepest descent of that field. One field answers
"how far is every frontier" at once (Yamauchi's nearest-frontier rule needs exactly that).
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import cv2
import numpy as np
from numba import njit

from pslam.core.geometry import GridSpec, wrap_angle
from pslam.core.pure_pursuit import forward_speed, heading_error, yaw_rate

SQRT2 = math.sqrt(2.0)


def clearance_map(tri_state: np.ndarray, spec: GridSpec) -> np.ndarray:
    """Distance (m, float32) from every cell to the nearest occupied cell (inf-free maps: large)."""
    not_occ = (np.asarray(tri_state) != 1).astype(np.uint8)
    return cv2.distanceTransform(not_occ, cv2.DIST_L2, 5) * np.float32(spec.resolution)


@njit(cache=True)
def _dijkstra_heap(step_cost, start_r, start_c, max_dist):
    """:func:`_dijkstra` with a binary heap (any range of step costs)."""
    h, w = step_cost.shape
    dist = np.full((h, w), np.inf)
    dist[start_r, start_c] = 0.0
    heap = [(0.0, start_r, start_c)]
    dr = (-1, -1, -1, 0, 0, 1, 1, 1)
    dc = (-1, 0, 1, -1, 1, -1, 0, 1)
    dl = (1.4142135623730951, 1.0, 1.4142135623730951, 1.0, 1.0, 1.4142135623730951, 1.0, 1.4142135623730951)
    while len(heap) > 0:
        d, r, c = heapq.heappop(heap)
        if d > dist[r, c] or d > max_dist:
            continue
        for k in range(8):
            rr = r + dr[k]
            cc = c + dc[k]
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            sc = step_cost[rr, cc]
            if not np.isfinite(sc):
                continue
            if dl[k] > 1.0 and (not np.isfinite(step_cost[r, cc]) or not np.isfinite(step_cost[rr, c])):
                continue                      # no diagonal step past a blocked side cell
            nd = d + dl[k] * sc
            if nd < dist[rr, cc]:
                dist[rr, cc] = nd
                heapq.heappush(heap, (nd, rr, cc))
    return dist


#: Step-cost ratios (largest diagonal step / smallest step) up to which :func:`_dijkstra` uses buckets.
_MAX_BUCKETS = 64


@njit(cache=True)
def _dijkstra(step_cost, start_r, start_c, max_dist):
    """Travel cost from (start_r, start_c); ``step_cost[r, c]`` is the cost of one straight step
    into a cell (metres × comfort factor; diagonal steps √2 that), ``inf`` for blocked cells.
    Returns a float64 field (inf = unreachable).

    Dial's bucket queue with the smallest step cost ``δ`` as the bucket width: a step adds at least
    ``δ``, so labels in the bucket being processed cannot lower each other below it and every cell
    is expanded at its final label (a label rounded into the current bucket is expanded there
    again). The field does not depend on the order cells are expanded in — each label is the least
    left-to-right floating-point sum over the paths to its cell — so it is the heap version's bit
    for bit (:func:`_dijkstra_heap`, used when the costs span more than :data:`_MAX_BUCKETS`
    buckets), at about 2/3 of its time on a 0.1 m office raster."""
    h, w = step_cost.shape
    lo = np.inf
    hi = 0.0
    for r in range(h):
        for c in range(w):
            v = step_cost[r, c]
            if np.isfinite(v):
                if v < lo:
                    lo = v
                if v > hi:
                    hi = v
    if not (lo > 0.0) or 1.4142135623730951 * hi / lo + 2 > _MAX_BUCKETS:
        return _dijkstra_heap(step_cost, start_r, start_c, max_dist)
    dist = np.full((h, w), np.inf)
    dist[start_r, start_c] = 0.0
    n_b = int(1.4142135623730951 * hi / lo) + 2      # a step never reaches past the next n_b - 1 buckets
    cap = 1024
    b_cell = np.empty((n_b, cap), np.int64)          # bucket b: cells (and labels) in the order added
    b_dist = np.empty((n_b, cap))
    count = np.zeros(n_b, np.int64)
    b_cell[0, 0] = start_r * w + start_c
    b_dist[0, 0] = 0.0
    count[0] = 1
    live = 1
    dr = (-1, -1, -1, 0, 0, 1, 1, 1)
    dc = (-1, 0, 1, -1, 1, -1, 0, 1)
    dl = (1.4142135623730951, 1.0, 1.4142135623730951, 1.0, 1.0, 1.4142135623730951, 1.0, 1.4142135623730951)
    k = 0
    while live > 0:
        b = k % n_b
        i = 0
        while i < count[b]:             # cells added to this bucket while it is processed come last
            cell = b_cell[b, i]
            d = b_dist[b, i]
            i += 1
            r = cell // w
            c = cell - r * w
            if d > dist[r, c] or d > max_dist:
                continue
            for q in range(8):
                rr = r + dr[q]
                cc = c + dc[q]
                if rr < 0 or rr >= h or cc < 0 or cc >= w:
                    continue
                sc = step_cost[rr, cc]
                if not np.isfinite(sc):
                    continue
                if dl[q] > 1.0 and (not np.isfinite(step_cost[r, cc]) or not np.isfinite(step_cost[rr, c])):
                    continue                  # no diagonal step past a blocked side cell
                nd = d + dl[q] * sc
                if nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    t = max(int(nd / lo), k) % n_b
                    if count[t] == cap:
                        grown = np.empty((n_b, 2 * cap), np.int64)
                        grown[:, :cap] = b_cell
                        b_cell = grown
                        grown_d = np.empty((n_b, 2 * cap))
                        grown_d[:, :cap] = b_dist
                        b_dist = grown_d
                        cap *= 2
                    b_cell[t, count[t]] = rr * w + cc
                    b_dist[t, count[t]] = nd
                    count[t] += 1
                    live += 1
        live -= count[b]
        count[b] = 0
        k += 1
    return dist


@njit(cache=True)
def _descend(dist, goal_r, goal_c, max_len):
    """Cells from the goal down the distance field to its zero (the start); (K, 2) rows/cols."""
    h, w = dist.shape
    out = np.empty((max_len, 2), np.int64)
    r, c = goal_r, goal_c
    n = 0
    out[n, 0], out[n, 1] = r, c
    n += 1
    while dist[r, c] > 0.0 and n < max_len:
        best, br, bc = dist[r, c], r, c
        for rr in range(max(r - 1, 0), min(r + 2, h)):
            for cc in range(max(c - 1, 0), min(c + 2, w)):
                if rr != r and cc != c and (not np.isfinite(dist[r, cc]) or not np.isfinite(dist[rr, c])):
                    continue                  # the same corner rule as the search
                if dist[rr, cc] < best:
                    best, br, bc = dist[rr, cc], rr, cc
        if br == r and bc == c:
            break
        r, c = br, bc
        out[n, 0], out[n, 1] = r, c
        n += 1
    return out[:n][::-1].copy()


@dataclass(frozen=True)
class PlannerConfig:
    """Planner parameters (metres).

    ``robot_radius``: cells nearer than ``robot_radius + margin`` to an obstacle are blocked.
    ``comfort``: within this distance of an obstacle (beyond the blocked band) a cell costs up to
    ``1 + comfort_weight`` per metre, so paths keep away from walls. ``unknown_cost``: cost per
    metre of an unknown cell (``inf`` = never enter unknown space).
    """

    robot_radius: float = 0.267
    margin: float = 0.1
    comfort: float = 0.5
    comfort_weight: float = 2.0
    unknown_cost: float = 1.5


def trail_mask(trail_xy, spec: GridSpec) -> np.ndarray:
    """Boolean raster of ``spec``: the cells on the polyline through the world points ``trail_xy``
    ``(N, 2)`` (m), 8-connected — where the robot's centre has been."""
    mask = np.zeros(spec.shape, np.uint8)
    pts = np.asarray(trail_xy, float).reshape(-1, 2)
    if len(pts):
        rc = spec.world_to_cell(pts)
        cv2.polylines(mask, [np.ascontiguousarray(rc[:, ::-1], np.int32).reshape(-1, 1, 2)], False, 1)
    return mask.astype(bool)


class GridPlanner:
    """Distance fields and paths over one tri-state raster (build one per map update).

    ``passable``: optional boolean raster of cells that stay open although nearer than
    ``robot_radius + margin`` to an obstacle (the robot's own trail: its centre has been there, so
    it fits; an occupied cell stays blocked), at the highest comfort cost.
    """

    def __init__(self, tri_state: np.ndarray, spec: GridSpec, config: PlannerConfig | None = None,
                 passable: np.ndarray | None = None):
        self.config = config or PlannerConfig()
        self.spec = spec
        self.tri_state = np.asarray(tri_state)
        self.passable = passable
        c = self.config
        clear = clearance_map(self.tri_state, spec)
        blocked_dist = c.robot_radius + c.margin
        cost = 1.0 + c.comfort_weight * np.clip(1.0 - (clear - blocked_dist) / c.comfort, 0.0, 1.0)
        cost = cost.astype(np.float64)
        cost[self.tri_state == -1] *= c.unknown_cost
        blocked = clear < blocked_dist
        if passable is not None:
            blocked &= ~(np.asarray(passable, bool) & (self.tri_state != 1))
        cost[blocked] = np.inf
        self.step_cost = cost * spec.resolution          # metres per cell step
        self.clearance = clear
        self._dist = None
        self._start = None

    def blocked(self) -> np.ndarray:
        """Boolean mask of cells the robot's centre cannot occupy."""
        return ~np.isfinite(self.step_cost)

    def distance_from(self, start_xy, max_dist: float = np.inf) -> np.ndarray:
        """Travel cost field (m, inf = unreachable) from world point ``start_xy``.

        If the start cell itself is blocked (the robot is close to a wall, or the map is noisy),
        the nearest unblocked cell within 1 m is used instead.
        """
        rc = self.spec.world_to_cell(np.asarray(start_xy, float))
        r, c = int(rc[0]), int(rc[1])
        r, c = self._nearest_free(r, c)
        self._dist = _dijkstra(self.step_cost, r, c, float(max_dist))
        self._start = (r, c)
        return self._dist

    def _nearest_free(self, r: int, c: int) -> tuple[int, int]:
        h, w = self.spec.shape
        r, c = min(max(r, 0), h - 1), min(max(c, 0), w - 1)
        if np.isfinite(self.step_cost[r, c]):
            return r, c
        k = int(math.ceil(1.0 / self.spec.resolution))
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        win = np.isfinite(self.step_cost[r0:r1, c0:c1])
        if not win.any():
            return r, c
        cand = np.argwhere(win)
        d2 = (cand[:, 0] + r0 - r) ** 2 + (cand[:, 1] + c0 - c) ** 2
        i = int(np.argmin(d2))
        return int(cand[i, 0] + r0), int(cand[i, 1] + c0)

    def path_to_cell(self, goal_rc) -> np.ndarray | None:
        """World path ``(K, 2)`` from the last :meth:`distance_from` start to cell ``goal_rc``,
        or None if unreachable."""
        if self._dist is None:
            raise RuntimeError("call distance_from(start_xy) first")
        r, c = int(goal_rc[0]), int(goal_rc[1])
        if not np.isfinite(self._dist[r, c]):
            return None
        cells = _descend(self._dist, r, c, self._dist.size)
        return self.spec.cell_to_world(cells)

    def plan(self, start_xy, goal_xy) -> np.ndarray | None:
        """World path from ``start_xy`` to ``goal_xy`` (metres), or None when unreachable."""
        self.distance_from(start_xy)
        rc = self.spec.world_to_cell(np.asarray(goal_xy, float))
        if not self.spec.contains(rc):
            return None
        return self.path_to_cell(rc)


def simplify_path(path: np.ndarray, tolerance: float = 0.05) -> np.ndarray:
    """Fewer waypoints, same route within ``tolerance`` metres (Douglas–Peucker, OpenCV)."""
    if path is None or len(path) < 3:
        return path
    p = np.asarray(path, np.float32).reshape(-1, 1, 2)
    return cv2.approxPolyDP(p, tolerance, False).reshape(-1, 2).astype(float)


class _Track:
    """A path being followed: vertices ``(K, 2)`` (world m), cumulative arc length, the arc lengths
    where the robot must (nearly) stop, and the robot's projection ``s`` on it (m, never backwards)."""

    def __init__(self, path: np.ndarray, turn_in_place: float):
        p = np.asarray(path, float).reshape(-1, 2)
        if len(p) == 1:
            p = np.vstack([p, p])
        self.path = p
        d = np.diff(p, axis=0)
        self.cum = np.concatenate([[0.0], np.cumsum(np.hypot(*d.T))])
        heading = np.arctan2(d[:, 1], d[:, 0])
        turn = np.abs(wrap_angle(np.diff(heading))) if len(heading) > 1 else np.zeros(0)
        # arc length of the vertices where the robot must (nearly) stop: sharp corners and the end
        self.stops = np.append(self.cum[1:-1][turn > turn_in_place], self.cum[-1])
        self.s = 0.0

    def point_at(self, s: float) -> np.ndarray:
        s = min(max(s, 0.0), self.cum[-1])
        i = min(int(np.searchsorted(self.cum, s, side="right")) - 1, len(self.path) - 2)
        seg = self.cum[i + 1] - self.cum[i]
        t = 0.0 if seg <= 0 else (s - self.cum[i]) / seg
        return self.path[i] + t * (self.path[i + 1] - self.path[i])

    def project(self, xy: np.ndarray) -> float:
        """Advance ``s`` to the nearest point of the path at or beyond it; returns ``s``."""
        a, b = self.path[:-1], self.path[1:]
        ab = b - a
        L2 = np.maximum((ab ** 2).sum(1), 1e-12)
        t = np.clip(((xy - a) * ab).sum(1) / L2, 0.0, 1.0)
        d = np.hypot(*(a + t[:, None] * ab - xy).T)
        s = self.cum[:-1] + t * np.sqrt(L2)
        ok = s >= self.s - 1e-9                 # never project backwards along the path
        if ok.any():
            k = np.flatnonzero(ok)[np.argmin(d[ok])]
            self.s = float(s[k])
        return self.s

    def to_stop(self) -> float:
        """Arc length (m) from ``s`` to the next vertex where the robot must stop."""
        if self.s + 1e-6 >= self.stops[-1]:
            return 0.0
        return float(self.stops[np.searchsorted(self.stops, self.s + 1e-6)] - self.s)


class PathFollower:
    """Pure pursuit along a world path, from the *estimated* pose; returns normalised (v, ω).

    The carrot is the point ``lookahead`` metres of arc length beyond the robot's projection on
    the path (the projection never moves backwards). Heading error ``e`` to the carrot gives
    ``ω = gain·e`` (clipped to ``max_turn`` rad/s, gentle enough for the Pioneer's 100 °/s²
    yaw acceleration); beyond ``turn_in_place`` rad the robot turns on the spot. ``max_speed`` /
    ``max_yaw_rate`` (m/s, rad/s) normalise the action; ``speed`` is the cruise speed (m/s).
    The robot brakes ahead of sharp corners and of the path's end so that, with deceleration
    ``max_accel`` (m/s²), it can stop there: ``v ≤ sqrt(2·a·d)`` with d the distance to the
    first path vertex whose turn exceeds ``turn_in_place``, plus a 0.05 m/s creep. The (v, ω) law is
    :mod:`pslam.core.pure_pursuit`'s, shared with the simulator's scripted
    :class:`~pslam.sim.drivers.WaypointFollower` (which picks its carrot on the current leg instead).

    **Stop before turning on the spot.** The follower keeps a model of the robot's forward speed:
    the commands it gave, ramped at ``max_accel`` over ``period`` seconds a call (the simulator's
    acceleration limit and control period), the way the robot's drive ramps them. When a new path
    (a changed goal) asks for a turn on the spot while that speed is above ``stop_speed`` m/s, the
    robot first brakes to ``stop_speed`` still steering along the *previous* path (planned clear
    of walls, and at most ``v²/2a`` of it is used: 0.37 m from 0.47 m/s; straight on where there
    is none), then turns. Turning while
    still rolling at speed curves the robot off both paths, into walls beside it (measured:
    goal switches at speed caused the goal-selection policy's wall contacts).
    """

    def __init__(self, lookahead: float = 0.4, speed: float = 0.6, turn_in_place: float = 0.7,
                 gain: float = 1.5, max_turn: float = 1.2, max_speed: float = 1.2,
                 max_yaw_rate: float = math.radians(300.0), goal_tolerance: float = 0.15,
                 max_accel: float = 0.3, period: float = 0.1, stop_speed: float = 0.05):
        self.max_accel = max_accel
        self.lookahead, self.speed, self.turn_in_place = lookahead, speed, turn_in_place
        self.gain, self.max_turn = gain, max_turn
        self.max_speed, self.max_yaw_rate, self.goal_tolerance = max_speed, max_yaw_rate, goal_tolerance
        self.period, self.stop_speed = period, stop_speed
        self._track: _Track | None = None
        self._braking: _Track | None = None     # the previous path, followed while braking
        self.v_model = 0.0                      # modelled forward speed of the robot, m/s

    def reset(self) -> None:
        """Forget the path and the modelled speed (a new episode: the robot stands still)."""
        self._track = self._braking = None
        self.v_model = 0.0

    @property
    def path(self) -> np.ndarray | None:
        """The path being followed ``(K, 2)`` (world m), or None."""
        return None if self._track is None else self._track.path

    def set_path(self, path: np.ndarray | None) -> None:
        """Follow ``path`` ``(K, 2)`` (world metres) from its start; None stops."""
        if self._track is not None and self.v_model > self.stop_speed:
            self._braking = self._track
        if path is None or len(path) == 0:
            self._track = None
            return
        self._track = _Track(path, self.turn_in_place)

    @property
    def done(self) -> bool:
        """True once the end of the path was reached (or no path is set)."""
        return self._track is None

    def _command(self, v: float, w: float) -> np.ndarray:
        dv = self.max_accel * self.period
        self.v_model += min(max(v - self.v_model, -dv), dv)
        return np.array([v / self.max_speed, w / self.max_yaw_rate], np.float32)

    def __call__(self, pose_xyt) -> np.ndarray:
        track = self._track
        if track is None:
            return self._command(0.0, 0.0)
        x, y, th = (float(v) for v in pose_xyt)
        xy = np.array([x, y])
        track.project(xy)
        if np.hypot(*(track.path[-1] - xy)) < self.goal_tolerance:
            # the end: callers may or may not send this stop, so the speed model keeps its value
            # (it can only overestimate the speed, which makes the next brake longer, not shorter)
            self._braking = track if self.v_model > self.stop_speed else None
            self._track = None
            return np.zeros(2, np.float32)
        err = heading_error((x, y, th), track.point_at(track.s + self.lookahead))
        w = yaw_rate(err, self.gain, self.max_turn)
        if abs(err) > self.turn_in_place:
            if self.v_model > self.stop_speed:   # still rolling: brake along the previous path first
                w = 0.0
                old = self._braking
                if old is not None:
                    old.project(xy)
                    e_old = heading_error((x, y, th), old.point_at(old.s + self.lookahead))
                    if abs(e_old) <= self.turn_in_place:
                        w = yaw_rate(e_old, self.gain, self.max_turn)
                return self._command(0.0, w)
            self._braking = None
            return self._command(0.0, w)
        self._braking = None
        v = forward_speed(err, self.speed, self.max_accel, track.to_stop(), self.turn_in_place, creep=0.05)
        return self._command(v, w)
