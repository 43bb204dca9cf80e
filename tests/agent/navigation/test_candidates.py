"""Goal candidates: candidate 0 is the nearest-frontier explorer's goal; features and their units."""
import math

import numpy as np
import pytest

from pslam.agent.navigation.candidates import CANDIDATE_FEATURES, goal_candidates
from pslam.agent.navigation.exploration import ExplorerConfig, FrontierExplorer, viewpoints
from pslam.agent.navigation.planning import GridPlanner
from pslam.agent.prediction.hypothesis import HypothesisLayer
from pslam.agent.prediction.registration import RigidTransform
from pslam.agent.slam.occupancy_grid import GridConfig, MapStore
from pslam.core.geometry import GridSpec
from pslam.sim.slam_env import PSlamEnv

F = {name: i for i, name in enumerate(CANDIDATE_FEATURES)}


def slot_room():
    """The exploration test's room (x 0-4 m) with a 0.4 m slot in its east wall onto open space, and
    a doorway in its north wall onto an unknown (walled) room: a reachable frontier and one only a
    viewpoint can serve."""
    spec = GridSpec(0.1, 0.0, 0.0, 80, 60)
    tri = np.full((60, 80), -1, np.int8)
    tri[0:40, 0:41] = 0
    tri[[0, 39], 0:41] = 1
    tri[:, [0, 40]] = 1
    tri[40:, :] = -1
    tri[18:22, 40] = 0                       # the slot, rows 18-21 (0.4 m)
    tri[14:26, 41:46] = 0                    # the glimpse through it
    tri[39, 10:20] = 0                       # a 1 m doorway north onto an unknown room (rows 40-49)
    tri[50, 0:41] = 1
    tri[39:51, [0, 40]] = 1
    return tri, spec


def explorer_goal(tri, spec, xy, predicted=None, blacklist=(), looked=()):
    ex = FrontierExplorer()
    ex._blacklist, ex._looked = list(blacklist), list(looked)
    goal = ex.choose_goal(tri, spec, xy, predicted)
    return goal, ex._looking, ex._looked


def test_candidate_zero_is_the_explorers_goal_on_a_hand_made_map():
    tri, spec = slot_room()
    kinds = set()
    for xy in [(1.0, 2.0), (3.5, 2.0), (1.5, 3.4), (2.0, 0.5), (3.0, 1.0)]:
        goal, looking, looked = explorer_goal(tri, spec, xy)
        cs = goal_candidates(tri, spec, xy)
        np.testing.assert_array_equal(cs[0].goal_xy, goal)
        assert cs[0].viewpoint == looking
        kinds.add(looking)
        assert [c.travel for c in cs] == sorted(c.travel for c in cs)         # cheapest first
        assert len({c.goal_rc for c in cs}) == len(cs)                         # no goal twice
        # viewpoints where the robot stands are reported as used, as the explorer records them
        assert len(cs.used_viewpoints) == len(looked)
        for a, b in zip(cs.used_viewpoints, looked):
            np.testing.assert_array_equal(a, b)
    assert kinds == {True, False}
    cs = goal_candidates(tri, spec, (1.0, 2.0))
    assert len(cs) == 2 and {c.viewpoint for c in cs} == {True, False}


def test_blacklist_and_used_viewpoints_apply_as_in_the_explorer():
    tri, spec = slot_room()
    xy = (1.0, 2.0)
    cs = goal_candidates(tri, spec, xy)
    looked = [c.goal_xy for c in cs if c.viewpoint]
    blacklist = [c.goal_xy for c in cs if not c.viewpoint][:1]
    goal, _, _ = explorer_goal(tri, spec, xy, blacklist=blacklist, looked=looked)
    cs2 = goal_candidates(tri, spec, xy, blacklist=blacklist, looked=looked)
    if goal is None:
        assert len(cs2) == 0
    else:
        np.testing.assert_array_equal(cs2[0].goal_xy, goal)
    for c in cs2:
        assert all(np.hypot(*(c.goal_xy - v)) > 0.5 for v in looked) or not c.viewpoint
        assert all(np.hypot(*(c.goal_xy - b)) > 0.5 for b in blacklist) or c.viewpoint


@pytest.mark.parametrize("world", ["l_corridor", "office"])
def test_candidate_zero_is_the_explorers_goal_along_an_exploration(world):
    """Known-pose maps along a frontier exploration: at every decision candidate 0 is the goal a
    fresh nearest-frontier explorer picks — plain, and prediction-aware with a mask (skip_trusted)."""
    env = PSlamEnv(world, config={"noise": False})
    obs, info = env.reset(seed=0)
    angles = env.lidar.config.angles()
    grid = MapStore(GridConfig(resolution=0.1, bounds=tuple(env.world.bounds))).new_grid()
    driver = FrontierExplorer()
    rng = np.random.default_rng(0)
    checked = 0
    for step in range(200):
        grid.integrate_scan(info["pose"], obs["lidar_ranges"], angles, env.lidar.config.range_max)
        tri = grid.tri_state()
        if step % 20 == 0:
            xy = info["pose"][:2]
            goal, looking, _ = explorer_goal(tri, grid.spec, xy)
            cs = goal_candidates(tri, grid.spec, xy, heading=info["pose"][2])
            assert (goal is None) == (len(cs) == 0)
            if goal is not None:
                np.testing.assert_array_equal(cs[0].goal_xy, goal)
                assert cs[0].viewpoint == looking
                checked += 1
            # a random "trusted prediction" over half of the unknown cells
            mask = (tri < 0) & (rng.random(tri.shape) < 0.5)
            goal, _, _ = explorer_goal(tri, grid.spec, xy, predicted=mask)
            cs = goal_candidates(tri, grid.spec, xy, mask, skip_trusted=True)
            assert (goal is None) == (len(cs) == 0)
            if goal is not None:
                np.testing.assert_array_equal(cs[0].goal_xy, goal)
        action = driver(tri, grid.spec, info["pose"])
        if driver.finished:
            break
        obs, _, _, _, info = env.step(action)
    assert checked >= 5


def test_features_and_their_units():
    tri, spec = slot_room()
    xy, heading = np.array([2.0, 2.0]), math.pi / 2          # facing north
    cs = goal_candidates(tri, spec, xy, heading=heading)
    for c in cs:
        f = c.features
        assert f.dtype == np.float32 and f.shape == (len(CANDIDATE_FEATURES),)
        dx, dy = c.goal_xy - xy
        assert f[F["distance_m"]] == pytest.approx(math.hypot(dx, dy), abs=1e-5)
        assert f[F["travel_m"]] >= f[F["distance_m"]] - 1e-5           # planner cost ≥ straight line
        assert f[F["frontier_m"]] == pytest.approx(cs.frontiers[c.cluster].size * spec.resolution)
        assert f[F["viewpoint"]] == float(c.viewpoint)
        b = math.atan2(dy, dx) - heading
        assert f[F["bearing_sin"]] == pytest.approx(math.sin(b), abs=1e-6)
        assert f[F["bearing_cos"]] == pytest.approx(math.cos(b), abs=1e-6)
        assert f[F["trusted_share"]] == 0.0 and f[F["psi_mean"]] == 0.0
        assert c.feature_dict()["travel_m"] == pytest.approx(c.travel)
    door = next(c for c in cs if not c.viewpoint)
    slot = next(c for c in cs if c.viewpoint)
    assert door.goal_xy[1] > 3.0 and door.features[F["bearing_cos"]] > 0.5    # north = ahead
    assert slot.goal_xy[0] > 2.5 and slot.features[F["bearing_sin"]] < -0.5   # east = to the right
    assert slot.target_rc[1] > 40                                              # it looks through the slot
    # the padded arrays the goal env observes
    feats, mask = cs.features(8), cs.mask(8)
    assert feats.shape == (8, len(CANDIDATE_FEATURES)) and mask.sum() == len(cs)
    assert not feats[len(cs):].any() and mask[:len(cs)].all()


def test_trusted_share_and_psi_mean():
    tri, spec = slot_room()
    xy = (2.0, 2.0)
    trusted = np.zeros(tri.shape, bool)
    trusted[40:, :] = tri[40:, :] < 0                        # everything north of the room is trusted
    layer = HypothesisLayer(tri.shape)
    rr, cc = np.mgrid[40:45, 5:25]
    layer.add(tri, rr.ravel(), cc.ravel(), np.zeros(rr.size, np.int8), 0.9, RigidTransform(0.0, 0.0, 0.0),
              (40, 5, 5, 20), (42, 15))
    cs = goal_candidates(tri, spec, xy, trusted, layer)
    door = next(c for c in cs if not c.viewpoint)
    slot = next(c for c in cs if c.viewpoint)
    assert door.features[F["trusted_share"]] == pytest.approx(1.0)
    assert door.features[F["psi_mean"]] == pytest.approx(0.9)
    assert slot.features[F["trusted_share"]] == 0.0 and slot.features[F["psi_mean"]] == 0.0
    # prediction-aware frontiers: the trusted doorway is no frontier any more
    aware = goal_candidates(tri, spec, xy, trusted, layer, skip_trusted=True)
    assert all(c.viewpoint for c in aware) and len(aware) >= 1
    with pytest.raises(ValueError, match="trusted"):
        goal_candidates(tri, spec, xy, trusted[:-1])


def test_max_candidates_and_an_explored_map():
    tri, spec = slot_room()
    assert len(goal_candidates(tri, spec, (2.0, 2.0), max_candidates=1)) == 1
    known = np.where(tri < 0, 1, tri).astype(np.int8)        # nothing unknown: no frontier, no candidate
    cs = goal_candidates(known, spec, (2.0, 2.0))
    assert len(cs) == 0 and cs.planner is None and not cs.mask(4).any()


def test_viewpoints_function_reports_the_viewpoints_the_robot_stands_on():
    tri, spec = slot_room()
    c = ExplorerConfig()
    target = np.array([[20, 43]])                            # beyond the slot
    for here, expect_used in [((3.9, 2.05), True), ((1.0, 2.0), False)]:
        planner = GridPlanner(tri, spec, c.planner)
        dist = planner.distance_from(here)
        vp, cost, used = viewpoints(tri, spec, dist, target, np.array(here), c.view_range, c.min_goal_distance,
                                    c.blacklist_radius)
        assert bool(used) == expect_used
        assert np.isfinite(cost[0]) or expect_used
        for v in used:                                        # used ones are never returned
            assert np.hypot(*(v - here)) < c.min_goal_distance
            assert not np.isfinite(cost[0]) or np.hypot(*(spec.cell_to_world(vp[0]) - v)) > c.blacklist_radius
        _, cost2, _ = viewpoints(tri, spec, dist, target, np.array(here), c.view_range, c.min_goal_distance,
                                 c.blacklist_radius, looked=[spec.cell_to_world(vp[0])])
        assert not np.isfinite(cost[0]) or cost2[0] > cost[0]  # a used viewpoint no longer qualifies
