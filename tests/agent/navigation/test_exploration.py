"""Frontier exploration on a map built with known poses (the SLAM-driven version lives in the
exploration environment)."""
import numpy as np
import pytest

from pslam.agent.navigation.exploration import FrontierExplorer
from pslam.agent.slam.occupancy_grid import GridConfig, MapStore
from pslam.sim.slam_env import PSlamEnv


def explore(world, max_steps, predicted_fn=None):
    env = PSlamEnv(world, config={"noise": False})
    obs, info = env.reset(seed=0)
    angles = env.lidar.config.angles()
    grid = MapStore(GridConfig(resolution=0.1, bounds=tuple(env.world.bounds))).new_grid()
    explorer = FrontierExplorer()
    collisions, travel, last = 0, 0.0, info["pose"][:2].copy()
    steps = 0
    for _ in range(max_steps):
        grid.integrate_scan(info["pose"], obs["lidar_ranges"], angles, env.lidar.config.range_max)
        tri = grid.tri_state()
        action = explorer(tri, grid.spec, info["pose"], predicted_fn(tri, grid.spec) if predicted_fn else None)
        if explorer.finished:
            break
        obs, _, _, _, info = env.step(action)
        steps += 1
        collisions += info["collision"]
        travel += float(np.hypot(*(info["pose"][:2] - last)))
        last = info["pose"][:2].copy()
    free, spec = env.world.reachable_floor(0.1)   # the wing behind the posts does not count
    return explorer, steps, collisions, travel, info["seen_area"] / (free.sum() * spec.cell_area)


def test_frontier_explorer_covers_the_l_corridor():
    explorer, steps, collisions, travel, coverage = explore("l_corridor", 1500)
    assert explorer.finished and steps < 1000
    assert coverage > 0.95 and collisions == 0


@pytest.mark.slow
def test_frontier_explorer_covers_the_office_within_a_step_bound():
    explorer, steps, collisions, travel, coverage = explore("office", 4000)
    assert explorer.finished and steps < 3000
    assert coverage > 0.97
    assert collisions < 0.03 * steps          # brushes against door jambs, never stuck


def test_predicted_cells_are_skipped():
    # everything predicted: no frontier is worth visiting, the explorer stops at once
    explorer, steps, *_ = explore("office", 50, predicted_fn=lambda tri, spec: np.ones(tri.shape, bool))
    assert explorer.finished and steps == 0


def test_unreachable_open_frontier_gets_a_viewpoint():
    # a room (x 0-4 m) whose east wall has a 0.4 m slot onto unexplored open space: the frontier
    # beyond the slot cannot be reached, so the explorer drives up to the slot to look through it,
    # and uses that viewpoint only once
    from pslam.core.geometry import GridSpec

    spec = GridSpec(0.1, 0.0, 0.0, 80, 40)
    tri = np.full((40, 80), -1, np.int8)
    tri[0:40, 0:41] = 0
    tri[[0, 39], 0:41] = 1
    tri[:, [0, 40]] = 1
    tri[18:22, 40] = 0                       # the slot, rows 18-21 (0.4 m)
    tri[14:26, 41:46] = 0                    # the glimpse through it
    explorer = FrontierExplorer()
    goal = explorer.choose_goal(tri, spec, (1.0, 2.0))
    assert explorer._looking
    assert 3.0 < goal[0] < 4.0 and abs(goal[1] - 2.0) < 0.5, goal
    # each viewpoint is used once (as after arriving there): they run out after a few looks
    looks = [goal]
    for _ in range(30):
        explorer._looked.append(looks[-1])
        goal = explorer.choose_goal(tri, spec, (1.0, 2.0))
        if goal is None or not explorer._looking:
            break
        looks.append(goal)
    assert goal is None and 1 <= len(looks) < 30, looks
    assert all(2.0 < x < 4.0 for x, _ in looks)
    # with viewpoints off the slot's frontier is simply unreachable
    from pslam.agent.navigation.exploration import ExplorerConfig
    assert FrontierExplorer(ExplorerConfig(view_range=0.0)).choose_goal(tri, spec, (1.0, 2.0)) is None


def test_shut_in_robot_squeezes_out_along_its_trail():
    """A room (x 0-4 m) whose doorway closed on the map to 0.5 m (a noisy jamb cell: centre
    clearance 0.3 m < robot radius + margin 0.367 m) and a corridor beyond it with a frontier. The
    robot drove in through the doorway: with its trail passable the explorer plans out the way
    it came; without, or for a gap it never passed, it finishes."""
    from pslam.agent.navigation.exploration import ExplorerConfig
    from pslam.agent.navigation.planning import GridPlanner, trail_mask
    from pslam.core.geometry import GridSpec

    spec = GridSpec(0.1, 0.0, 0.0, 120, 40)
    tri = np.full((40, 120), -1, np.int8)
    tri[:, 0:110] = 0                        # beyond x = 11 m unknown: a frontier out of view range
    tri[[0, 39], :] = 1
    tri[:, [0, 40]] = 1
    tri[17:22, 40] = 0                       # the doorway: rows 17-21 free (0.5 m between wall cells)
    trail = [(x, 1.95) for x in np.arange(6.0, 1.0, -0.05)]      # in from the corridor through the door
    here = trail[-1]
    assert GridPlanner(tri, spec).plan(here, (6.0, 2.0)) is None            # shut in on the map
    assert GridPlanner(tri, spec, passable=trail_mask(trail, spec)).plan(here, (6.0, 2.0)) is not None

    def explorer(trail_xy, squeeze=True):
        ex = FrontierExplorer(ExplorerConfig(squeeze_trail=squeeze))
        ex._trail = [np.array(p) for p in trail_xy]
        return ex

    goal = explorer(trail).choose_goal(tri, spec, here)
    assert goal is not None and goal[0] > 10.5
    assert explorer(trail, squeeze=False).choose_goal(tri, spec, here) is None
    # a trail that never went through the doorway opens nothing
    assert explorer([(x, 1.95) for x in np.arange(3.5, 1.0, -0.05)]).choose_goal(tri, spec, here) is None


def test_trusted_prediction_mask_rules():
    from pslam.agent.navigation.exploration import trusted_prediction_mask
    from pslam.agent.prediction.hypothesis import HypothesisLayer
    from pslam.agent.prediction.registration import RigidTransform

    tf = RigidTransform(0.0, 0.0, 0.0)
    tri = np.full((20, 30), -1, np.int8)
    layer = HypothesisLayer(tri.shape)

    def add(c0, psi, chained):
        rr, cc = np.mgrid[0:10, c0:c0 + 10]
        return layer.add(tri, rr.ravel(), cc.ravel(), np.zeros(100, np.int8), psi, tf, (0, c0, 10, 10),
                         (5, c0 + 5), chained=chained)

    add(0, 0.85, False)
    add(10, 0.85, True)
    add(20, 0.7, False)

    def cols(m):
        return sorted({int(c) // 10 for c in np.nonzero(m)[1]})

    assert cols(trusted_prediction_mask(layer, tri, 0.8)) == [0, 1]          # Ψ below 0.8 is not trusted
    assert cols(trusted_prediction_mask(layer, tri, 0.8, psi_trust_chained=0.9)) == [0]
    assert cols(trusted_prediction_mask(layer, tri, 0.8, psi_trust_chained=float("inf"))) == [0]
    assert cols(trusted_prediction_mask(layer, tri, 0.6)) == [0, 1, 2]


def test_last_resort_skips_frontiers_onto_slivers_of_unknown():
    from pslam.agent.navigation.exploration import next_to_unknown
    from pslam.agent.prediction.frontier import Frontier

    tri = np.zeros((40, 40), np.int8)
    tri[5, 10:13] = -1                       # a 3-cell sliver of unknown wall (a door jamb)
    tri[20:30, 20:30] = -1                   # a 100-cell unknown room
    sliver = Frontier(np.array([[4, 10], [4, 11], [4, 12]]), np.array([4.0, 11.0]), (4, 11))
    room = Frontier(np.array([[19, 20], [19, 21], [4, 30]]), np.array([19.0, 20.5]), (19, 20))
    kept = next_to_unknown([sliver, room], tri, None, 50)
    assert len(kept) == 1 and kept[0].cells.tolist() == [[19, 20], [19, 21]]   # only cells next to the room
    predicted = np.zeros_like(tri, bool)
    predicted[20:30, 20:26] = True           # trusted predictions leave 40 cells of the room unknown
    assert next_to_unknown([sliver, room], tri, predicted, 50) == []
    assert len(next_to_unknown([sliver, room], tri, None, 3)) == 2
