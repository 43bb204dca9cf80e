"""Frontier exploration (Yamauchi 1997) on the agent's own map, optionally prediction-aware.

At each decision the explorer takes the tri-state map (int8: 1 occupied, 0 free, -1 unknown),
finds the frontier clusters (:mod:`pslam.agent.prediction.frontier`), computes one Dijkstra travel-distance
field from the *estimated* robot position (:class:`~pslam.agent.navigation.planning.GridPlanner`) and drives
to the reachable frontier cell with the smallest travel distance (nearest frontier), following
the path with pure pursuit. It re-decides every ``replan_every`` steps, when the path ends, or
after ``give_up_steps`` without reaching the goal (which is then blacklisted).

**Viewpoints**: a frontier cell the robot cannot reach (seen through an opening narrower than the
robot, e.g. between the posts that bar the office's wing, and not merely in the band along a wall
where the robot's centre cannot stand) is explored by *looking*: its goal is
the observed-free reachable cell within ``view_range`` metres with a line of sight to it (no
occupied cell between) that minimises the travel there plus the straight distance. A
viewpoint is used once: on arrival it is blacklisted (looking again from the same spot shows
nothing new).

**Prediction-aware** variant: cells already covered by a trusted prediction (a confirmed or
high-Ψ hypothesis, supplied as a boolean mask) no longer count as unknown when frontiers are
found, so frontiers whose unknown side is predicted are skipped: the robot only travels where
prediction cannot help. A prediction rarely covers a whole room, though: where it ends, unknown
floor goes on, and that edge touches no observed-free cell, so it is no frontier of the observed
map (a room seen through its door is predicted a metre deep, and the rest of it is hidden behind the
prediction). With the mask of the trusted cells predicted *free* (``predicted_free``), the
trusted-free cells next to unknown cells outside the mask are frontier cells too — **frontiers behind
predictions**; the robot drives into the predicted space towards them (the planner crosses unknown
cells) until it sees what lies beyond. ``behind_predictions="last"`` (default) uses them only when
no other frontier is left, so that the explorer first does exactly what it did without them;
``"nearest"`` ranks them with the others. A hypothesis that is retired leaves the layer, so its
cells are unknown again and their frontiers come back. When even those give no goal (every frontier
cell left lies in the band along a wall, e.g. where a predicted room meets the unknown rest of it
along the corridor wall), the **last resort** looks at them from viewpoints, which may stand on
trusted predicted-free cells: the robot drives into the predicted room until it sees past it —
for frontier cells next to an unknown region not covered by trusted predictions of at least
``last_resort_m2`` (1 m²; generated office 65 left 17 m² there): the slivers of unknown wall at
the door of a predicted room (0.1-0.2 m² each in the office) are not worth entering the room for
(the office tour drove 26 m more, 46 %, into predicted rooms for 0.1 % of coverage).

**Squeezing out** (``squeeze_trail``): a doorway the robot drove through can close on the map (a
noisy wall cell in a 0.1 m raster) to less than the planner's ``robot_radius + margin``, leaving
the robot in a room with nothing reachable. Before it finishes, the explorer plans once more with
the cells of its own (estimated) trail passable — its centre has been there, so it fits — and
drives out the way it came in. (Measured on the Intel lab as a ROS map, RBPF in the loop: the
nearest-frontier explorer finished shut in a small room at 0.33 coverage.) Gaps the robot never
passed stay closed: it does not try to squeeze between the office wing's posts.

**Retrying given-up goals** (``retry_given_up``, on for the prediction-aware explorer of
:func:`pslam.eval.episodes.run_exploration`): ``give_up_steps`` is a time budget, so a goal farther
than the robot drives in that time is given up although the robot was getting there, and its
frontier is lost for the rest of the episode. With the option, when no goal is left, the given-up
goals are forgiven once (the blacklist is cleared) and tried again; from then on a goal is given up
only after ``give_up_steps`` without getting :data:`PROGRESS_M` closer to it (travel cost), and a
goal given up near a forgiven one stays given up.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from pslam.agent.navigation.planning import GridPlanner, PathFollower, PlannerConfig, simplify_path, trail_mask
from pslam.agent.prediction.frontier import Frontier, find_frontiers
from pslam.core.geometry import GridSpec

#: when the prediction-aware explorer drives to frontiers behind its trusted predictions (module docstring)
BEHIND_PREDICTIONS = ("last", "nearest")


@dataclass(frozen=True)
class ExplorerConfig:
    """``replan_every``: steps between re-decisions. ``min_frontier``: smallest frontier cluster
    (cells). ``min_goal_distance``: frontier cells nearer than this (m) to the robot are skipped
    (it is standing on them). ``blacklist_radius``: goals the robot failed to reach within
    ``give_up_steps`` are excluded within this radius (m). ``view_range``: unreachable frontier
    cells up to this far (m) from a reachable cell get a viewpoint (module docstring); 0 = off.
    ``behind_predictions``: ``"last"`` or ``"nearest"``, when frontiers behind trusted predictions
    count (module docstring; only with a ``predicted_free`` mask). ``retry_given_up``: retry the
    given-up goals once before finishing (module docstring). ``squeeze_trail``: when no goal is
    reachable, plan once more with the robot's own trail passable before finishing (module
    docstring). ``last_resort_m2``: the last resort looks only at frontier cells next to an
    unknown, untrusted region of at least this area (m²; module docstring)."""

    replan_every: int = 10
    min_frontier: int = 6
    min_goal_distance: float = 0.4
    give_up_steps: int = 150
    blacklist_radius: float = 0.5
    view_range: float = 4.0
    behind_predictions: str = "last"
    retry_given_up: bool = False
    squeeze_trail: bool = True
    last_resort_m2: float = 1.0
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    def __post_init__(self):
        if self.behind_predictions not in BEHIND_PREDICTIONS:
            raise ValueError(f"behind_predictions must be one of {BEHIND_PREDICTIONS}, got {self.behind_predictions!r}")


#: directions marched from an unreachable frontier cell to find its viewpoints
VIEW_DIRECTIONS = 48
#: travel cost (m) the robot must gain on a retried goal to keep trying it (``retry_given_up``)
PROGRESS_M = 0.2


class FrontierExplorer:
    """Nearest-frontier explorer producing normalised (v, ω) actions; see the module docstring."""

    def __init__(self, config: ExplorerConfig | None = None, follower: PathFollower | None = None):
        self.config = config or ExplorerConfig()
        self.follower = follower or PathFollower()
        self.reset()

    def reset(self) -> None:
        """Forget the current goal, path and blacklist."""
        self.goal_xy: np.ndarray | None = None
        self.finished = False
        self._since_plan = 10 ** 9
        self._goal_steps = 0
        self._blacklist: list[np.ndarray] = []
        self._looked: list[np.ndarray] = []     # viewpoints already used
        self._looking = False                   # the current goal is a viewpoint
        self._forgiven: list[np.ndarray] = []   # blacklisted goals retried (retry_given_up)
        self._goal_cost = self._best_cost = np.inf   # travel cost to the goal: at the last decision, lowest
        self._stalled = 0                       # steps since the goal last got PROGRESS_M closer
        self._trail: list = []                  # estimated positions, one a call (squeeze_trail)
        self.follower.reset()

    def choose_goal(self, tri: np.ndarray, spec: GridSpec, position_xy,
                    predicted: np.ndarray | None = None,
                    predicted_free: np.ndarray | None = None) -> np.ndarray | None:
        """The nearest reachable frontier cell (world metres) and its path, or None.

        ``predicted``: boolean mask of cells covered by trusted predictions (same shape as ``tri``).
        ``predicted_free``: those of them predicted free (module docstring: frontiers behind
        predictions); None: none.
        """
        c = self.config
        tiers = [None]                            # frontiers behind predictions: last, or with the others
        if predicted_free is not None:
            tiers = [None, predicted_free] if c.behind_predictions == "last" else [predicted_free]
        for squeeze in (False, True):
            if squeeze and not (c.squeeze_trail and self._trail):
                break
            passable = trail_mask(self._trail, spec) if squeeze else None    # built only when needed
            for free in tiers:
                frontiers = aware_frontiers(tri, c.min_frontier, predicted, free)
                goal = self._goal_among(frontiers, tri, spec, position_xy, passable) if frontiers else None
                if goal is not None:
                    return goal
            if predicted_free is not None and frontiers:
                # last resort (module docstring): look at frontier cells in the wall band too, from
                # trusted predicted-free cells as well — those that open onto a region worth seeing
                frontiers = next_to_unknown(frontiers, tri, predicted, c.last_resort_m2 / spec.resolution ** 2)
                goal = self._goal_among(frontiers, tri, spec, position_xy, passable,
                                        look_from=predicted_free) if frontiers else None
                if goal is not None:
                    return goal
        return None

    def _goal_among(self, frontiers, tri, spec: GridSpec, position_xy, passable=None,
                    look_from=None) -> np.ndarray | None:
        """The goal among ``frontiers`` (see :meth:`choose_goal`), planned with ``passable`` cells
        open (:class:`GridPlanner`); ``look_from`` (a mask, the last resort): viewpoints also for
        cells in the wall band, and standing on its cells too."""
        c = self.config
        planner = GridPlanner(tri, spec, c.planner, passable)
        dist = planner.distance_from(position_xy)
        cells = np.concatenate([f.cells for f in frontiers])
        d = dist[cells[:, 0], cells[:, 1]]
        xy = spec.cell_to_world(cells)
        here = np.asarray(position_xy, float)
        ok = np.isfinite(d) & (np.hypot(*(xy - here).T) >= c.min_goal_distance)
        for b in self._blacklist:
            ok &= np.hypot(*(xy - b).T) > c.blacklist_radius
        goal = cells.copy()                       # the cell to drive to (a viewpoint for look targets)
        look = np.zeros(len(cells), bool)
        # viewpoints only for cells in open space the robot cannot get to (not for cells in the
        # band along walls where its centre cannot stand, which the lidar covers in passing)
        far = ~np.isfinite(d)
        if look_from is None:
            far &= ~planner.blocked()[cells[:, 0], cells[:, 1]]
        if c.view_range > 0 and far.any():
            vp, vcost, used = viewpoints(tri, spec, dist, cells[far], here, c.view_range,
                                         c.min_goal_distance, c.blacklist_radius, self._looked, look_from)
            self._looked.extend(used)                  # standing on them: they have been used
            idx = np.flatnonzero(far)
            good = np.isfinite(vcost)
            for b in self._blacklist:
                good &= np.hypot(*(xy[idx] - b).T) > c.blacklist_radius
            goal[idx[good]], d[idx[good]], look[idx[good]], ok[idx[good]] = vp[good], vcost[good], True, True
        if not ok.any():
            return None
        i = np.flatnonzero(ok)[np.argmin(d[ok])]
        path = planner.path_to_cell(goal[i])
        self.follower.set_path(simplify_path(path))
        self._looking = bool(look[i])
        self._goal_cost = float(d[i])
        return spec.cell_to_world(goal[i][None])[0] if look[i] else xy[i]

    def __call__(self, tri: np.ndarray, spec: GridSpec, pose_xyt, predicted: np.ndarray | None = None,
                 predicted_free: np.ndarray | None = None) -> np.ndarray:
        """One action from the current map and the *estimated* pose ``(x, y, θ)``; ``predicted`` /
        ``predicted_free`` as :meth:`choose_goal`."""
        c = self.config
        self._trail.append(np.asarray(pose_xyt[:2], float))
        self._since_plan += 1
        self._goal_steps += 1
        self._stalled += 1
        if self.goal_xy is not None and self._gave_up():
            (self._looked if self._looking else self._blacklist).append(self.goal_xy)  # stop trying it
            self.goal_xy = None
        if self.goal_xy is not None and self._looking and self.follower.done:
            self._looked.append(self.goal_xy)        # arrived at a viewpoint: it has been used
        if self.goal_xy is None or self.follower.done or self._since_plan >= c.replan_every:
            previous = self.goal_xy
            self.goal_xy = self.choose_goal(tri, spec, pose_xyt[:2], predicted, predicted_free)
            if self.goal_xy is None and c.retry_given_up and self._forgive():
                self.goal_xy = self.choose_goal(tri, spec, pose_xyt[:2], predicted, predicted_free)
            self._since_plan = 0
            if self.goal_xy is None:
                self.finished = True
                return np.zeros(2, np.float32)
            if previous is None or np.hypot(*(self.goal_xy - previous)) > c.blacklist_radius:
                self._goal_steps = self._stalled = 0
                self._best_cost = self._goal_cost
            elif self._goal_cost < self._best_cost - PROGRESS_M:
                self._stalled, self._best_cost = 0, self._goal_cost
        self.finished = False
        return self.follower(pose_xyt)

    def _gave_up(self) -> bool:
        """Whether to stop trying the current goal: ``give_up_steps`` on it — or, once given-up goals
        are being retried, ``give_up_steps`` without getting :data:`PROGRESS_M` closer to it."""
        budget = self.config.give_up_steps
        return self._goal_steps > budget and (not self._forgiven or self._stalled > budget)

    def _forgive(self) -> bool:
        """Retry the given-up goals (``retry_given_up``): clear the blacklist, except points within
        ``blacklist_radius`` of ones forgiven before (those stay given up); False if none is left."""
        r = self.config.blacklist_radius
        again = [b for b in self._blacklist if any(np.hypot(*(b - f)) <= r for f in self._forgiven)]
        fresh = [b for b in self._blacklist if not any(np.hypot(*(b - f)) <= r for f in self._forgiven)]
        if not fresh:
            return False
        self._blacklist = again
        self._forgiven.extend(fresh)
        return True


def aware_frontiers(tri, min_size: int, predicted=None, predicted_free=None) -> list[Frontier]:
    """The explorer's frontier clusters (at least ``min_size`` cells): free cells of ``tri`` next to
    unknown cells, where the cells of ``predicted`` (the trusted-prediction mask) do not count as
    unknown, and the unknown cells of ``predicted_free`` (trusted and predicted free) count as free
    — frontiers behind predictions (module docstring). Both None: the plain frontiers."""
    tri = np.asarray(tri)
    unknown = tri < 0
    if predicted is not None:
        unknown &= ~np.asarray(predicted, bool)
    view = tri
    if predicted_free is not None:
        free = np.asarray(predicted_free, bool) & (tri < 0)
        unknown &= ~free
        if free.any():
            view = tri.astype(np.int8, copy=True)
            view[free] = 0
    return find_frontiers(view, min_size=min_size, predictable=unknown)


def next_to_unknown(frontiers: list[Frontier], tri, predicted, min_cells: float) -> list[Frontier]:
    """The parts of ``frontiers`` whose cells have a 4-neighbour in an unknown region of at least
    ``min_cells`` cells (4-connected unknown cells of ``tri`` that the ``predicted`` mask does not
    cover; None: all unknown cells)."""
    unk = np.asarray(tri) < 0
    if predicted is not None:
        unk &= ~np.asarray(predicted, bool)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(unk.astype(np.uint8), connectivity=4)
    big = stats[:, cv2.CC_STAT_AREA] >= min_cells
    big[0] = False                                # label 0: the known / trusted cells
    H, W = unk.shape
    out = []
    for f in frontiers:                           # loop over clusters (a few), not cells
        r, c = f.cells[:, 0], f.cells[:, 1]
        keep = np.zeros(len(r), bool)
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            rr, cc = np.clip(r + dr, 0, H - 1), np.clip(c + dc, 0, W - 1)
            keep |= big[lab[rr, cc]]
        if keep.any():
            out.append(Frontier(f.cells[keep], f.centroid, f.target))
    return out


def viewpoints(tri, spec: GridSpec, dist, targets, here, view_range: float, min_goal_distance: float = 0.4,
               blacklist_radius: float = 0.5, looked=(),
               stand_on=None) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """For unreachable frontier cells ``targets`` (K, 2): the best viewpoint (row, col) and its
    cost (travel + straight distance, m; inf where none qualifies), and the viewpoints found where
    the robot stands (world xy, to be recorded as used by the caller).

    ``dist``: the travel field from the robot (:meth:`GridPlanner.distance_from`); ``here``: the
    robot's world position. Rays are marched from each target in ``VIEW_DIRECTIONS`` directions up
    to ``view_range`` m; the first reachable, observed-free cell on a ray before any occupied cell
    is a viewpoint with a line of sight; the cheapest one over the rays is kept. Viewpoints within
    ``blacklist_radius`` m of one in ``looked`` (used already, world xy), or nearer than
    ``min_goal_distance`` m to the robot (then returned as used), do not qualify. ``stand_on``: a
    mask of further (unknown) cells a viewpoint may be on, e.g. trusted predicted-free cells.
    """
    standable = np.asarray(tri) == 0
    if stand_on is not None:
        standable = standable | np.asarray(stand_on, bool)
    reach = np.isfinite(dist) & standable
    K = len(targets)
    vp = np.zeros((K, 2), np.int64)
    cost = np.full(K, np.inf)
    if not reach.any() or K == 0:
        return vp, cost, []
    n = int(np.ceil(view_range / spec.resolution))
    ang = np.linspace(0.0, 2.0 * np.pi, VIEW_DIRECTIONS, endpoint=False)
    k = np.arange(1, n + 1, dtype=np.float64)
    rr = np.rint(targets[:, 0, None, None] + np.sin(ang)[None, :, None] * k).astype(np.int64)
    cc = np.rint(targets[:, 1, None, None] + np.cos(ang)[None, :, None] * k).astype(np.int64)
    H, W = reach.shape
    inside = (rr >= 0) & (rr < H) & (cc >= 0) & (cc < W)
    rr, cc = np.clip(rr, 0, H - 1), np.clip(cc, 0, W - 1)
    wall = (np.asarray(tri)[rr, cc] == 1) | ~inside          # (K, D, n)
    good = reach[rr, cc] & inside
    first_wall = np.where(wall.any(2), wall.argmax(2), n)
    first_good = np.where(good.any(2), good.argmax(2), n)
    ok = first_good < first_wall                               # (K, D)
    j = np.minimum(first_good, n - 1)
    vr = np.take_along_axis(rr, j[..., None], 2)[..., 0]
    vc = np.take_along_axis(cc, j[..., None], 2)[..., 0]
    vxy = spec.cell_to_world(np.stack([vr, vc], -1).reshape(-1, 2)).reshape(K, -1, 2)
    near_robot = ok & (np.hypot(*np.moveaxis(vxy - here, -1, 0)) < min_goal_distance)
    used = list(vxy[near_robot])                               # standing there: it has been used
    ok &= ~near_robot
    for v in [*looked, *used]:
        ok &= np.hypot(*np.moveaxis(vxy - v, -1, 0)) > blacklist_radius
    ray_cost = np.where(ok, dist[vr, vc] + (j + 1) * spec.resolution, np.inf)
    best = ray_cost.argmin(1)
    idx = np.arange(K)
    cost = ray_cost[idx, best]
    vp = np.stack([vr[idx, best], vc[idx, best]], -1)
    return vp, cost, used


def trusted_prediction_mask(layer, tri: np.ndarray, psi_trust: float = 0.8,
                            psi_trust_chained: float | None = None) -> np.ndarray:
    """Unknown cells of ``tri`` predicted by a *trusted* hypothesis of ``layer`` (a
    :class:`~pslam.agent.prediction.hypothesis.HypothesisLayer`): one that verification confirmed, or an
    active one whose Ψ ≥ ``psi_trust`` — or ≥ ``psi_trust_chained`` (default: ``psi_trust``;
    ``inf``: never) for one made from predicted cells (``Hypothesis.chained``). Retired hypotheses
    never count."""
    from pslam.agent.prediction.hypothesis import CONFIRMED, RETIRED

    hyps = layer.hypotheses
    if not hyps:
        return np.zeros(np.shape(tri), bool)
    chained = psi_trust if psi_trust_chained is None else psi_trust_chained
    trusted = np.array([h.status == CONFIRMED or
                        (h.status != RETIRED and h.psi >= (chained if h.chained else psi_trust))
                        for h in hyps])
    owner = layer.owner
    return (np.asarray(tri) < 0) & (owner >= 0) & trusted[np.maximum(owner, 0)]
