"""The prediction-aware explorer finishes only when no unknown floor it can get to is left outside its
trusted predictions: frontiers behind predictions, retired predictions, retried given-up goals.

Most tests run a small grid simulation (:class:`GridWorld`): a true raster, a 360° ray-cast "lidar"
and unicycle motion from the explorer's normalised actions — fast, no SLAM, no simulator."""
import math

import cv2
import gymnasium as gym
import numpy as np
import pytest

from pslam.agent.navigation.candidates import goal_candidates
from pslam.agent.navigation.exploration import (
    ExplorerConfig,
    FrontierExplorer,
    aware_frontiers,
    trusted_prediction_mask,
)
from pslam.agent.navigation.planning import GridPlanner
from pslam.agent.prediction.hypothesis import HypothesisLayer
from pslam.agent.prediction.registration import RigidTransform
from pslam.core.geometry import GridSpec

RES = 0.1
MAX_YAW_RATE = math.radians(300.0)      # PathFollower's default normalisation


def two_rooms():
    """10 m × 6 m: a corridor (y 0-2 m) and two rooms north of it (x 0-5 m: A, x 5-10 m: B), each
    with a 1 m door in the corridor's north wall (row 20): A's at x 2-3 m, B's at x 7-8 m."""
    truth = np.zeros((60, 100), np.int8)
    truth[[0, 59], :] = 1
    truth[:, [0, 99]] = 1
    truth[20, :] = 1
    truth[20, 20:30] = 0
    truth[20, 70:80] = 0
    truth[20:, 50] = 1
    return truth, GridSpec(RES, 0.0, 0.0, 100, 60)


def room_a_prediction(shape):
    """A trusted hypothesis for room A's first 2.5 m (rows 21-45): free inside, walls at its sides —
    what a predictor extrapolates from a glimpse through the door. Rows 46-58 stay unknown."""
    rr, cc = np.mgrid[21:46, 0:51]
    states = np.where((cc == 0) | (cc == 50), 1, 0).astype(np.int8)
    layer = HypothesisLayer(shape)
    h = layer.add(np.full(shape, -1, np.int8), rr.ravel(), cc.ravel(), states.ravel(), 0.95,
                  RigidTransform(0.0, 0.0, 0.0), (21, 0, 25, 51), (33, 25))
    return layer, h


class GridWorld:
    """Ray-cast mapping at the true pose on a known raster, and unicycle motion."""

    def __init__(self, truth, spec, start=(1.0, 1.0, 0.0), lidar_range=3.0, rays=180, dt=0.1):
        self.truth, self.spec, self.dt = truth, spec, dt
        self.pose = np.array(start, float)
        self.tri = np.full(truth.shape, -1, np.int8)
        n = int(lidar_range / spec.resolution)
        self._k = np.arange(1, n + 1, dtype=float)
        self._ang = np.linspace(0, 2 * np.pi, rays, endpoint=False)
        self.travel = 0.0
        self.scan()

    def scan(self):
        r0, c0 = self.spec.world_to_cell(self.pose[:2])
        H, W = self.truth.shape
        rr = np.clip(np.rint(r0 + np.sin(self._ang)[:, None] * self._k), 0, H - 1).astype(int)
        cc = np.clip(np.rint(c0 + np.cos(self._ang)[:, None] * self._k), 0, W - 1).astype(int)
        wall = self.truth[rr, cc] == 1
        first = np.where(wall.any(1), wall.argmax(1), len(self._k))
        seen = np.arange(len(self._k))[None, :] <= first[:, None]
        self.tri[r0, c0] = 0
        self.tri[rr[seen], cc[seen]] = self.truth[rr[seen], cc[seen]]

    def step(self, action, max_speed=1.2, max_yaw_rate=MAX_YAW_RATE):
        v, w = float(action[0]) * max_speed, float(action[1]) * max_yaw_rate
        x, y, th = self.pose
        nx, ny = x + v * self.dt * math.cos(th), y + v * self.dt * math.sin(th)
        if self.truth[tuple(self.spec.world_to_cell(np.array([nx, ny])))] == 1:
            nx, ny = x, y                          # bumped into a wall: no move
        self.travel += math.hypot(nx - x, ny - y)
        self.pose = np.array([nx, ny, th + w * self.dt])
        self.scan()

    def floor(self):
        """The floor connected to the start (every cell the lidar can show from there)."""
        free = (self.truth == 0).astype(np.uint8)
        _, lab = cv2.connectedComponents(free, connectivity=4)
        r, c = self.spec.world_to_cell(self.pose[:2])
        return lab == lab[r, c]


def explore(world, explorer, layer=None, behind=True, max_steps=2500, each=None):
    """Drive ``explorer`` until it finishes; the trusted mask (and, with ``behind``, its predicted-free
    part) from ``layer`` at every step, as :func:`pslam.eval.episodes._explore` passes them."""
    for step in range(max_steps):
        mask = free = None
        if layer is not None:
            mask = trusted_prediction_mask(layer, world.tri)
            free = mask & (layer.state == 0) if behind else None
        if each is not None:
            each(step, world, mask, free)
        action = explorer(world.tri, world.spec, world.pose, mask, free)
        if explorer.finished:
            return step, mask
        world.step(action)
    return max_steps, mask


def uncovered(world, mask):
    """Floor cells still unknown and not covered by a trusted prediction."""
    out = world.floor() & (world.tri < 0)
    return out & ~mask if mask is not None else out


def test_a_room_behind_a_trusted_prediction_was_left_unexplored_and_now_is_not():
    truth, spec = two_rooms()
    floor_cells = int((truth == 0).sum())
    # old rule: trusted cells are merely not unknown; the rest of room A hides behind them
    world = GridWorld(truth, spec)
    layer, _ = room_a_prediction(truth.shape)
    steps_old, mask = explore(world, FrontierExplorer(), layer, behind=False)
    left_old = uncovered(world, mask)
    assert left_old[46:59, 1:50].sum() > 0.8 * 13 * 49          # room A beyond the prediction: unseen
    # frontiers behind predictions: the robot crosses the predicted space and looks
    world = GridWorld(truth, spec)
    layer, _ = room_a_prediction(truth.shape)
    steps_new, mask = explore(world, FrontierExplorer(), layer)
    left_new = uncovered(world, mask)
    assert steps_new > steps_old
    assert left_new.sum() < 0.01 * floor_cells, left_new.sum()
    assert left_new[46:59, 1:50].sum() < 0.05 * 13 * 49                # bits in corners at most


def test_finishing_means_no_frontier_is_left_even_behind_predictions():
    """When the aware explorer finishes, its own map has no frontier (behind predictions included)
    it could still drive to or look at, and candidate 0 tracked its goal all along."""
    truth, spec = two_rooms()
    world = GridWorld(truth, spec)
    layer, _ = room_a_prediction(truth.shape)
    explorer = FrontierExplorer(ExplorerConfig(retry_given_up=True))      # as run_exploration's aware explorer
    checked = []

    def same_goal_as_candidates(step, world, mask, free):
        if step % 50:
            return
        probe = FrontierExplorer()
        probe._blacklist, probe._looked = list(explorer._blacklist), list(explorer._looked)
        goal = probe.choose_goal(world.tri, spec, world.pose[:2], mask, free)
        cs = goal_candidates(world.tri, spec, world.pose[:2], mask, layer, skip_trusted=True,
                             blacklist=explorer._blacklist, looked=explorer._looked)
        assert (goal is None) == (len(cs) == 0)
        if goal is not None:
            np.testing.assert_array_equal(cs[0].goal_xy, goal)
            checked.append(bool(free[cs[0].goal_rc]))          # a goal in predicted-free space?

    _, mask = explore(world, explorer, layer, each=same_goal_as_candidates)
    assert explorer.finished
    assert True in checked and False in checked                 # both kinds of goal came up
    free = mask & (layer.state == 0)
    planner = GridPlanner(world.tri, spec, explorer.config.planner)
    dist = planner.distance_from(world.pose[:2])
    for f in aware_frontiers(world.tri, explorer.config.min_frontier, mask, free):
        reach = np.isfinite(dist[f.cells[:, 0], f.cells[:, 1]])
        assert not reach.any(), f.cells[reach][:5]


def test_behind_predictions_last_keeps_the_ordinary_frontiers_first():
    truth, spec = two_rooms()
    tri = np.where(truth == 1, 1, -1).astype(np.int8)
    tri[1:20, 1:99] = 0                               # the corridor is known, both rooms are not
    tri[20, 20:30] = 0
    tri[20, 70:80] = 0
    layer, _ = room_a_prediction(truth.shape)
    mask = trusted_prediction_mask(layer, tri)
    free = mask & (layer.state == 0)
    xy = (2.5, 1.0)                                   # at room A's door: its frontier behind the prediction is nearer
    last = FrontierExplorer().choose_goal(tri, spec, xy, mask, free)
    nearest = FrontierExplorer(ExplorerConfig(behind_predictions="nearest")).choose_goal(tri, spec, xy, mask, free)
    assert last[0] > 6.5 and last[1] < 2.2           # room B's door: an ordinary frontier
    assert nearest[0] < 5.0 and nearest[1] > 4.0      # the edge of room A's prediction
    assert FrontierExplorer().choose_goal(tri, spec, xy, mask) == pytest.approx(last)   # no free mask: as before
    tri[20, 70:80] = 1                                # room B's door shut: only room A's hidden part is left
    assert FrontierExplorer().choose_goal(tri, spec, xy, mask) is None            # the old rule stops here
    goal = FrontierExplorer().choose_goal(tri, spec, xy, mask, free)
    assert goal is not None and goal[1] > 4.0
    cs = goal_candidates(tri, spec, xy, mask, layer, skip_trusted=True)
    np.testing.assert_array_equal(cs[0].goal_xy, goal)
    with pytest.raises(ValueError, match="behind_predictions"):
        ExplorerConfig(behind_predictions="first")


def test_a_retired_prediction_is_unknown_again_for_frontiers():
    truth, spec = two_rooms()
    tri = np.where(truth == 1, 1, -1).astype(np.int8)
    tri[1:20, 1:99] = 0
    tri[20, 20:30] = 0                                # room A's door open, room B's shut
    tri[20, 70:80] = 1
    layer, h = room_a_prediction(truth.shape)
    mask = trusted_prediction_mask(layer, tri)
    assert mask[21:46, 1:50].all()
    door_frontier = [f for f in aware_frontiers(tri, 6, mask, mask & (layer.state == 0)) if (f.cells[:, 0] == 19).any()]
    assert not door_frontier                          # the door opens onto trusted cells: no frontier there
    layer.retire(h)
    mask = trusted_prediction_mask(layer, tri)
    assert not mask.any()
    goal = FrontierExplorer().choose_goal(tri, spec, (1.0, 1.0), mask, mask & (layer.state == 0))
    assert goal is not None and 1.9 < goal[0] < 3.1 and goal[1] < 2.1   # the door itself again
    cs = goal_candidates(tri, spec, (1.0, 1.0), mask, layer, skip_trusted=True)
    np.testing.assert_array_equal(cs[0].goal_xy, goal)


def long_corridor():
    """A 30 m × 1.6 m corridor known up to x = 28 m: one frontier, far away."""
    spec = GridSpec(RES, 0.0, 0.0, 300, 16)
    tri = np.full((16, 300), -1, np.int8)
    tri[:, :281] = 0
    tri[[0, 15], :281] = 1
    tri[:, 0] = 1
    return tri, spec


@pytest.mark.parametrize("retry", [False, True])
def test_a_goal_given_up_is_retried_once_and_kept_while_the_robot_gets_closer(retry):
    tri, spec = long_corridor()
    ex = FrontierExplorer(ExplorerConfig(retry_given_up=retry))
    pose = np.array([1.0, 0.8, 0.0])
    budget = ex.config.give_up_steps
    for _ in range(budget + 1):                       # standing still: the goal is given up
        ex(tri, spec, pose)
    if not retry:
        ex(tri, spec, pose)
        assert ex.finished and len(ex._blacklist) == 1
        return
    # forgiven and tried again; now kept as long as the robot gets closer (the time budget is not
    # enough for 27 m: the old rule gives up at the same distance)
    for _ in range(3 * budget):
        ex(tri, spec, pose)
        assert not ex.finished
        pose = pose + np.array([0.03, 0.0, 0.0])
    assert len(ex._forgiven) == 1 and not ex._blacklist and ex.goal_xy[0] > 27.5
    for _ in range(budget + 12):                      # stuck again: given up for good
        ex(tri, spec, pose)
    assert ex.finished and len(ex._blacklist) == 1


@pytest.mark.slow
def test_prediction_aware_episode_on_a_generated_office_covers_the_floor():
    """Oracle mapping, generated office 65 (a development seed): the old aware explorer stopped at
    0.73 combined coverage with 40 m² of reachable floor unknown and unpredicted."""
    import pslam  # noqa: F401
    from pslam.eval.episodes import run_exploration
    from pslam.sim.world.office_generator import generate_office

    env = gym.make("PSlam/Office-Explore-v0", world=generate_office(65),
                   config={"slam": "oracle", "coverage_goal": 1.0}, max_episode_steps=4000)
    r = run_exploration(env, "prediction-aware", seed=0)
    base = env.unwrapped
    observed, _, spec = base.agent.combined()
    mask = trusted_prediction_mask(base.agent.predictor.layer, observed)
    left = base.reachable & (observed < 0) & ~mask
    assert r.finished and r.coverage[-1] > 0.99
    assert left.sum() * spec.cell_area < 1.0
    env.close()
