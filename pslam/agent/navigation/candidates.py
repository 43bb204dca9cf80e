"""Candidate exploration goals for a goal-selecting policy (Active Neural SLAM's global policy,
MapExRL-style frontier choice): up to K goals on the agent's own map, each with features.

:func:`goal_candidates` takes what :meth:`FrontierExplorer.choose_goal
<pslam.agent.navigation.exploration.FrontierExplorer.choose_goal>` takes (tri-state map, its
:class:`~pslam.core.geometry.GridSpec`, the *estimated* robot position, optionally the trusted-prediction
mask of :func:`~pslam.agent.navigation.exploration.trusted_prediction_mask`) and applies the same
rules with the same :class:`~pslam.agent.navigation.exploration.ExplorerConfig`, but instead of
the single nearest goal it returns one candidate per frontier cluster:

* **frontier candidate** — the cluster's reachable cell with the smallest travel cost (the cell the
  nearest-frontier explorer would drive to if only that cluster existed);
* **viewpoint candidate** — for a cluster with cells the robot cannot reach (in open space beyond
  an opening narrower than the robot), the cheapest viewpoint looking at one of them
  (:func:`~pslam.agent.navigation.exploration.viewpoints`); a cluster that is partly reachable and
  partly only visible gives both.

Candidates are sorted by travel cost (ties: the order in which the explorer scans the cells), so
**candidate 0 is the nearest-frontier explorer's goal** on the same map and pose; two candidates with
the same goal cell are merged (the cheaper kept). The blacklist and used-viewpoint lists play the
roles of the explorer's ``_blacklist`` / ``_looked``. With ``skip_trusted`` the frontiers are the
prediction-aware explorer's, frontiers behind trusted predictions included (the edges of the trusted
predicted-free space onto unknown space; with ``behind_predictions="last"`` only once no other
candidate is left, as the explorer; see :mod:`pslam.agent.navigation.exploration`).

Features (:data:`CANDIDATE_FEATURES`, one float32 row per candidate):

======================  ===========================================================================
``travel_m``            the ranking cost (m): the planner's travel cost to the goal (path length
                        weighted by the comfort and unknown-cell factors of
                        :class:`~pslam.agent.navigation.planning.PlannerConfig`, so ≥ the path
                        length); for a viewpoint plus the straight distance to the cell it looks at
``distance_m``          straight distance robot → goal (m)
``frontier_m``          the cluster's size: frontier cells × resolution (m of frontier)
``trusted_share``       share (0-1) of the cluster's unknown side (unknown 4-neighbours of its cells)
                        covered by the trusted-prediction mask (0 without a mask)
``viewpoint``           1 for a viewpoint candidate, else 0
``bearing_sin``,        sine and cosine of the goal's bearing relative to the estimated heading
``bearing_cos``         (0 rad = straight ahead, positive = to the left)
``psi_mean``            mean Ψ (0-1) of the live (not retired) hypotheses owning cells of the
                        unknown side (0 without a hypothesis layer or with none touching it)
======================  ===========================================================================
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pslam.agent.navigation.exploration import ExplorerConfig, aware_frontiers, viewpoints
from pslam.agent.navigation.planning import GridPlanner, trail_mask
from pslam.agent.prediction.frontier import Frontier
from pslam.agent.prediction.hypothesis import RETIRED
from pslam.core.geometry import GridSpec

#: Names (and order) of the per-candidate features; units in the module docstring.
CANDIDATE_FEATURES = ("travel_m", "distance_m", "frontier_m", "trusted_share", "viewpoint",
                      "bearing_sin", "bearing_cos", "psi_mean")

_NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1))


@dataclass
class Candidate:
    """One goal. ``goal_rc`` / ``goal_xy``: the cell to drive to (row, col) and its centre (world m);
    ``target_rc``: the frontier cell it serves (the goal itself, or the cell a viewpoint looks at);
    ``cluster``: index into :attr:`CandidateSet.frontiers`; ``features``: (F,) float32, see
    :data:`CANDIDATE_FEATURES`."""

    goal_rc: tuple[int, int]
    goal_xy: np.ndarray
    target_rc: tuple[int, int]
    viewpoint: bool
    cluster: int
    features: np.ndarray

    @property
    def travel(self) -> float:
        """The ranking cost (m)."""
        return float(self.features[0])

    def feature_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(CANDIDATE_FEATURES, self.features)}


@dataclass
class CandidateSet:
    """The candidates of one map and pose, cheapest first. ``planner``: the planner whose travel field
    (from the robot) ranked them — :meth:`GridPlanner.path_to_cell` gives a path to any goal;
    None when there was no frontier. ``used_viewpoints``: viewpoints found where the robot stands
    (world xy): the caller records them as used, as the explorer does."""

    candidates: list[Candidate]
    frontiers: list[Frontier] = field(default_factory=list)
    planner: GridPlanner | None = None
    used_viewpoints: list[np.ndarray] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.candidates)

    def __getitem__(self, i: int) -> Candidate:
        return self.candidates[i]

    def features(self, k: int) -> np.ndarray:
        """(k, F) float32: the first ``k`` candidates' features, zero rows for empty slots."""
        out = np.zeros((k, len(CANDIDATE_FEATURES)), np.float32)
        for i, cand in enumerate(self.candidates[:k]):
            out[i] = cand.features
        return out

    def mask(self, k: int) -> np.ndarray:
        """(k,) bool: True for the slots holding a candidate."""
        return np.arange(k) < len(self.candidates)


def goal_candidates(tri: np.ndarray, spec: GridSpec, position_xy, trusted: np.ndarray | None = None,
                    layer=None, *, heading: float = 0.0, max_candidates: int = 8,
                    config: ExplorerConfig | None = None, skip_trusted: bool = False,
                    blacklist=(), looked=(), trusted_free: np.ndarray | None = None,
                    trail_xy=None) -> CandidateSet:
    """Up to ``max_candidates`` goals on ``tri`` from the estimated ``position_xy`` (module docstring).

    ``trusted``: bool mask of unknown cells covered by trusted predictions (``trusted_share``);
    with ``skip_trusted`` those cells no longer count as unknown when frontiers are found (the
    prediction-aware explorer's frontiers), else frontiers are the plain ones. ``layer``: the
    predictor's :class:`~pslam.agent.prediction.hypothesis.HypothesisLayer` on the same raster
    (``psi_mean``). ``heading``: estimated heading (rad) for the bearing features. ``config``: the
    explorer's rules (default :class:`ExplorerConfig`). ``blacklist`` / ``looked``: world points of
    failed goals and of used viewpoints (the explorer's lists). ``trail_xy``: the robot's estimated
    positions so far (world m), for the explorer's squeeze fallback (``config.squeeze_trail``). ``trusted_free``: with
    ``skip_trusted``, the trusted cells predicted free, whose edges onto unknown space are frontiers
    too (frontiers behind predictions, when ``config.behind_predictions`` says, as the explorer's
    ``predicted_free``); default: ``trusted`` cells the ``layer`` predicts free (none without a layer).
    """
    c = config or ExplorerConfig()
    tri = np.asarray(tri)
    raw_unknown = tri < 0
    trusted_mask = skip = free = None
    if trusted is not None:
        trusted_mask = np.asarray(trusted, bool)
        if trusted_mask.shape != tri.shape:
            raise ValueError(f"trusted: shape {trusted_mask.shape} != map shape {tri.shape}")
        if skip_trusted:
            skip = trusted_mask
            if trusted_free is not None:
                free = np.asarray(trusted_free, bool)
                if free.shape != tri.shape:
                    raise ValueError(f"trusted_free: shape {free.shape} != map shape {tri.shape}")
            elif layer is not None and tuple(layer.shape) == tri.shape:
                free = trusted_mask & (layer.state == 0)
    if layer is not None and tuple(layer.shape) != tri.shape:
        raise ValueError(f"layer: shape {tuple(layer.shape)} != map shape {tri.shape}")
    # the explorer's tiers (FrontierExplorer.choose_goal): frontiers behind predictions last, or with the others
    tiers = [None] if free is None else ([None, free] if c.behind_predictions == "last" else [free])
    used: list[np.ndarray] = []
    for squeeze in (False, True):         # the explorer's squeeze fallback: its trail passable
        if squeeze and not (c.squeeze_trail and trail_xy is not None and len(trail_xy)):
            break
        passable = trail_mask(trail_xy, spec) if squeeze else None
        for tier in tiers:
            frontiers = aware_frontiers(tri, c.min_frontier, skip, tier)
            out = _candidates(frontiers, tri, spec, position_xy, trusted_mask, layer, raw_unknown, heading,
                              max_candidates, c, blacklist, [*looked, *used], passable)
            used.extend(out.used_viewpoints)
            if len(out):
                break
        if len(out):
            break
    out.used_viewpoints = used
    return out


def _candidates(frontiers, tri, spec, position_xy, trusted_mask, layer, raw_unknown, heading, max_candidates,
                c: ExplorerConfig, blacklist, looked, passable=None) -> CandidateSet:
    """:func:`goal_candidates` on one set of frontier clusters (``passable``: see :class:`GridPlanner`)."""
    if not frontiers:
        return CandidateSet([])
    # --- the explorer's per-cell rules (FrontierExplorer._goal_among), kept cell for cell
    planner = GridPlanner(tri, spec, c.planner, passable)
    dist = planner.distance_from(position_xy)
    cells = np.concatenate([f.cells for f in frontiers])
    cluster = np.repeat(np.arange(len(frontiers)), [len(f.cells) for f in frontiers])
    d = dist[cells[:, 0], cells[:, 1]]
    xy = spec.cell_to_world(cells)
    here = np.asarray(position_xy, float)[:2]
    ok = np.isfinite(d) & (np.hypot(*(xy - here).T) >= c.min_goal_distance)
    for b in blacklist:
        ok &= np.hypot(*(xy - b).T) > c.blacklist_radius
    goal = cells.copy()
    look = np.zeros(len(cells), bool)
    used: list[np.ndarray] = []
    far = ~np.isfinite(d) & ~planner.blocked()[cells[:, 0], cells[:, 1]]
    if c.view_range > 0 and far.any():
        vp, vcost, used = viewpoints(tri, spec, dist, cells[far], here, c.view_range, c.min_goal_distance,
                                     c.blacklist_radius, looked)
        idx = np.flatnonzero(far)
        good = np.isfinite(vcost)
        for b in blacklist:
            good &= np.hypot(*(xy[idx] - b).T) > c.blacklist_radius
        goal[idx[good]], d[idx[good]], look[idx[good]], ok[idx[good]] = vp[good], vcost[good], True, True
    # --- one representative per (cluster, kind): its cheapest cell, the first one on ties
    reps = []
    for kind in (False, True):
        sel = np.flatnonzero(ok & (look == kind))
        if not sel.size:
            continue
        order = sel[np.lexsort((sel, d[sel], cluster[sel]))]       # by cluster, then cost, then index
        first = np.r_[True, cluster[order][1:] != cluster[order][:-1]]
        reps.extend(order[first].tolist())
    reps = np.asarray(reps, np.int64)
    reps = reps[np.lexsort((reps, d[reps]))]                         # cheapest first, scan order on ties
    seen: set[tuple[int, int]] = set()
    chosen = []
    for i in reps:
        key = (int(goal[i, 0]), int(goal[i, 1]))
        if key in seen:
            continue
        seen.add(key)
        chosen.append(int(i))
        if len(chosen) >= max_candidates:
            break
    # --- features
    side = _unknown_side(frontiers, sorted({int(cluster[i]) for i in chosen}), raw_unknown)
    psi = _psi(layer)
    out = []
    for i in chosen:
        k = int(cluster[i])
        rr, cc = side[k]
        n_side = len(rr)
        share = float(trusted_mask[rr, cc].mean()) if (trusted_mask is not None and n_side) else 0.0
        psi_mean = 0.0
        if psi is not None and n_side:
            owners = np.unique(layer.owner[rr, cc])
            owners = owners[owners >= 0]
            vals = psi[owners]
            vals = vals[np.isfinite(vals)]
            psi_mean = float(vals.mean()) if vals.size else 0.0
        gxy = spec.cell_to_world(goal[i][None])[0]
        dx, dy = gxy - here
        bearing = math.atan2(dy, dx) - float(heading)
        f = np.array([d[i], math.hypot(dx, dy), frontiers[k].size * spec.resolution, share, float(look[i]),
                      math.sin(bearing), math.cos(bearing), psi_mean], np.float32)
        out.append(Candidate((int(goal[i, 0]), int(goal[i, 1])), gxy, (int(cells[i, 0]), int(cells[i, 1])),
                             bool(look[i]), k, f))
    return CandidateSet(out, frontiers, planner, list(used))


def _unknown_side(frontiers: list[Frontier], clusters, unknown: np.ndarray) -> dict[int, tuple]:
    """For each cluster index: (rows, cols) of the distinct unknown 4-neighbours of its cells."""
    H, W = unknown.shape
    out = {}
    for k in clusters:
        rc = frontiers[k].cells
        nb = np.concatenate([rc + np.array(o) for o in _NEIGHBOURS])
        inside = (nb[:, 0] >= 0) & (nb[:, 0] < H) & (nb[:, 1] >= 0) & (nb[:, 1] < W)
        nb = nb[inside]
        nb = nb[unknown[nb[:, 0], nb[:, 1]]]
        if len(nb):
            nb = np.unique(nb, axis=0)
        out[k] = (nb[:, 0], nb[:, 1])
    return out


def _psi(layer) -> np.ndarray | None:
    """Ψ per hypothesis id (NaN for retired ones), or None without a layer."""
    if layer is None:
        return None
    hyps = layer.hypotheses
    return np.array([np.nan if h.status == RETIRED else float(h.psi) for h in hyps], np.float64) \
        if hyps else np.zeros(0)
