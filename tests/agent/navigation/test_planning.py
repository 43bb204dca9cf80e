"""Planner and path follower on ground-truth rasters."""
import math

import numpy as np
import pytest

from pslam.agent.navigation.planning import GridPlanner, PathFollower, PlannerConfig, simplify_path
from pslam.core.geometry import GridSpec
from pslam.sim.slam_env import PSlamEnv
from pslam.sim.world.loading import load_world


def office_tri(res=0.1):
    occ, spec = load_world("office").occupancy_raster(res)
    return np.where(occ, 1, 0).astype(np.int8), spec


def test_path_keeps_clear_of_walls_and_unreachable_is_none():
    tri, spec = office_tri()
    pl = GridPlanner(tri, spec)
    path = pl.plan((1.0, 10.0), (14.0, 15.0))      # corridor → a northern room
    assert path is not None and np.hypot(*(path[-1] - (14.0, 15.0))) < 0.1
    rc = spec.world_to_cell(path)
    assert (pl.clearance[rc[:, 0], rc[:, 1]] >= 0.267 + 0.05 - 1e-6).all()
    steps = np.hypot(*np.diff(path, axis=0).T)
    assert steps.max() < 0.1 * 1.5                   # 8-connected, no jumps
    assert pl.plan((1.0, 10.0), (27.0, 10.0)) is None   # the wing behind the posts


def test_distance_field_is_geodesic():
    tri = np.zeros((50, 50), np.int8)
    tri[10:40, 25] = 1                                # a wall with open ends
    spec = GridSpec(0.1, 0.0, 0.0, 50, 50)
    pl = GridPlanner(tri, spec, PlannerConfig(robot_radius=0.05, margin=0.0, comfort_weight=0.0))
    d = pl.distance_from((1.0, 2.5))
    straight = 3.0
    behind = d[25, 35]                                # (3.55, 2.55): straight line crosses the wall
    assert behind > straight + 1.0
    assert np.isinf(d[tri == 1]).all()


def test_unknown_space_cost_and_blocking():
    tri = np.full((30, 60), -1, np.int8)
    tri[10:20, :] = 0
    spec = GridSpec(0.1, 0.0, 0.0, 60, 30)
    blocked = GridPlanner(tri, spec, PlannerConfig(unknown_cost=np.inf))
    assert blocked.plan((0.5, 1.5), (5.5, 0.5)) is None   # goal in unknown space
    open_ = GridPlanner(tri, spec, PlannerConfig(unknown_cost=1.5))
    assert open_.plan((0.5, 1.5), (5.5, 0.5)) is not None


def test_follower_drives_a_planned_path_without_collision():
    tri, spec = office_tri()
    path = simplify_path(GridPlanner(tri, spec).plan((1.0, 10.0), (14.0, 15.0)))
    env = PSlamEnv("office", config={"noise": False})
    obs, info = env.reset(seed=0)
    follower = PathFollower()
    follower.set_path(path)
    for _ in range(600):
        obs, _, _, _, info = env.step(follower(info["pose"]))
        assert not info["collision"]
        if follower.done:
            break
    assert follower.done and np.hypot(*(info["pose"][:2] - (14.0, 15.0))) < 0.3


def test_follower_command_is_the_pure_pursuit_law():
    """On a straight 10 m path, 0.2 m to its side: carrot 0.4 m ahead on the path, ω = gain·e,
    v = cruise · (1 − |e| / turn_in_place) (far from the end, no braking); facing away: turn on the spot."""
    f = PathFollower()
    f.set_path(np.array([[0.0, 0.0], [10.0, 0.0]]))
    v, w = f((0.0, 0.2, 0.0))
    e = math.atan2(-0.2, 0.4)
    assert w == pytest.approx(1.5 * e / math.radians(300.0), rel=1e-6)
    assert v == pytest.approx(0.6 * (1 - abs(e) / 0.7) / 1.2, rel=1e-6)
    v, w = f((0.0, 0.0, 2.0))
    assert v == 0.0 and w == pytest.approx(-1.2 / math.radians(300.0), rel=1e-6)   # capped at max_turn


def test_follower_brakes_along_the_old_path_before_turning_on_the_spot():
    """Rolling at cruise speed down a straight path, a new goal behind the robot: the follower
    first brakes with the old path's steering (ω = 0 on a straight path) until its model of the
    robot's speed — the commands ramped at max_accel over the control period — is down to
    stop_speed, and only then turns on the spot."""
    f = PathFollower(max_accel=0.3, period=0.1, stop_speed=0.05)
    f.set_path(np.array([[0.0, 0.0], [20.0, 0.0]]))
    x = 0.0
    for _ in range(40):                                  # speed up along +x
        v, w = f((x, 0.0, 0.0))
        x += f.v_model * 0.1
    assert f.v_model > 0.5
    f.set_path(np.array([[x, 0.0], [x - 5.0, 0.0]]))     # the goal is now behind
    braking = 0
    while f.v_model > 0.05:
        v, w = f((x, 0.0, 0.0))
        assert v == 0.0 and w == 0.0                     # straight stop, no turn while rolling
        x += f.v_model * 0.1
        braking += 1
    assert braking == pytest.approx(0.6 / 0.03, abs=2)   # 0.6 m/s at 0.03 m/s per call
    v, w = f((x, 0.0, 0.0))
    assert v == 0.0 and abs(w) > 0.1                     # stopped: now it turns
    f.reset()
    assert f.v_model == 0.0 and f.done
    f.set_path(np.array([[0.0, 0.0], [-5.0, 0.0]]))      # standing still: turns at once
    v, w = f((0.0, 0.0, 0.0))
    assert v == 0.0 and abs(w) > 0.1


@pytest.mark.slow
def test_goal_switch_at_speed_does_not_hit_the_wall_beside():
    """The shipped policy on held-out generated office 10 with the RBPF in the loop (30 particles):
    it switched to a goal behind the robot while the robot rolled at 0.47 m/s, 0.5 m from a wall,
    and the turn on the spot while rolling scraped the wall for 19 steps. Now: none."""
    import gymnasium as gym

    import pslam  # noqa: F401
    from pslam.learning.evaluation import EvalSettings, load_policy, policy_episode, shipped_policy_path, world_arg
    pytest.importorskip("sb3_contrib")
    s = EvalSettings(particles=30, max_sim_steps=1000)
    env = gym.make("PSlam/Office-ExploreGoal-v0", world=world_arg("gen:10"),
                   config={"explore": s.explore_config(), "max_sim_steps": 1000}, max_episode_steps=1000)
    res = policy_episode(env, load_policy(str(shipped_policy_path())), seed=0)
    env.close()
    assert res.collisions == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bucket_dijkstra_equals_the_heap_one_bit_for_bit(seed):
    """Dial's buckets give the heap Dijkstra's field exactly: blocked cells, the corner rule, a
    distance limit, costs that spread over many buckets, and the heap fallback past the limit."""
    from pslam.agent.navigation.planning import _MAX_BUCKETS, _dijkstra, _dijkstra_heap

    rng = np.random.default_rng(seed)
    for shape, spread in (((120, 170), 4.5), ((60, 90), 30.0), ((40, 50), 3 * _MAX_BUCKETS)):
        cost = rng.uniform(1.0, spread, shape) * 0.1
        cost[rng.random(shape) < 0.2] = np.inf
        cost[20, 30] = 0.1
        for max_dist in (np.inf, 2.5):
            np.testing.assert_array_equal(_dijkstra(cost, 20, 30, max_dist), _dijkstra_heap(cost, 20, 30, max_dist))
    world_cost = GridPlanner(np.zeros((80, 80), np.int8), GridSpec(0.1, 0.0, 0.0, 80, 80)).step_cost
    np.testing.assert_array_equal(_dijkstra(world_cost, 40, 40, np.inf), _dijkstra_heap(world_cost, 40, 40, np.inf))
