"""Worlds imported from ROS maps: the lidar sees every occupied pixel the physics collides with, the
scored ground truth is the map's, and the map reader names the field it rejects."""
import cv2
import gymnasium as gym
import numpy as np
import pytest

import pslam  # noqa: F401  (registers the environments)
from pslam.core.geometry import GridSpec
from pslam.eval.episodes import run_exploration
from pslam.io.rosmap import MapFileError, read_ros_map, write_ros_map
from pslam.sim.lidar import RayCaster
from pslam.sim.world.loading import load_world
from pslam.sim.world.rosmap_import import world_from_occupancy
from pslam.sim.world.world import WorldFileError


def _room_with_one_pixel_wall():
    """A 5 m x 5 m room at 5 cm with a one-pixel wall along row 50 from column 60 to the east wall."""
    spec = GridSpec(0.05, 0.0, 0.0, 100, 100)
    occ = np.zeros(spec.shape, bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    occ[50, 60:] = True
    return occ, spec


@pytest.mark.parametrize("dy", [-0.024, -0.01, 0.0, 0.013, 0.024])
def test_one_pixel_wall_stops_the_beam_along_its_row(dy):
    occ, spec = _room_with_one_pixel_wall()
    world = world_from_occupancy(occ, spec, "room")
    y = spec.cell_to_world([50, 0])[1] + dy           # within the wall's pixel row
    dist, _ = RayCaster.from_world(world).cast([2.45, y], [0.0])
    assert dist[0] == pytest.approx(3.0 - 2.45, abs=1e-3)   # the wall's west pixel edge at x = 3.0 m


def test_no_beam_passes_through_an_occupied_pixel():
    rng = np.random.default_rng(7)
    for trial in range(6):
        h, w = (int(v) for v in rng.integers(20, 50, 2))
        spec = GridSpec(0.05, float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5)), w, h)
        occ = rng.random((h, w)) < 0.08                # scattered pixels and thin lines
        img = np.zeros((h, w), np.uint8)
        for _ in range(4):
            p = rng.integers(0, [w, h], (2, 2))
            cv2.line(img, tuple(map(int, p[0])), tuple(map(int, p[1])), 1, 1, cv2.LINE_8)
        occ |= img.astype(bool)
        caster = RayCaster.from_world(world_from_occupancy(occ, spec, "noise", start=None))
        free = np.argwhere(~occ)
        origins = spec.cell_to_world(free[rng.choice(len(free), 30)])
        angles = rng.uniform(-np.pi, np.pi, (30, 64))
        dist, _ = caster.cast_many(origins, angles)
        reach = np.minimum(dist, 4.0) - 0.002          # stop just before the hit
        t = np.linspace(0.0, 1.0, 400)[None, None, :] * reach[..., None]
        x = origins[:, 0, None, None] + t * np.cos(angles)[..., None]
        y = origins[:, 1, None, None] + t * np.sin(angles)[..., None]
        cx, cy = (x - spec.origin_x) / spec.resolution, (y - spec.origin_y) / spec.resolution
        inner = (np.abs(cx - np.floor(cx) - 0.5) < 0.47) & (np.abs(cy - np.floor(cy) - 0.5) < 0.47)
        r, c = np.floor(cy).astype(int), np.floor(cx).astype(int)
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        hit = np.zeros_like(inside)
        hit[inside] = occ[r[inside], c[inside]]
        assert not (hit & inner).any(), f"trial {trial}: a beam crossed an occupied pixel"


def _log_like_map():
    """A ROS map as made from a log: a 7 m x 5 m two-room building at 5 cm with one-pixel outer
    walls, unknown around it, an open door to unmapped space, free 'rays' seen through a window
    and an unknown patch inside (behind furniture)."""
    state = np.full((140, 180), -1, np.int8)
    r0, r1, c0, c1 = 20, 120, 20, 160
    state[r0:r1 + 1, c0:c1 + 1] = 0
    state[[r0, r1], c0:c1 + 1] = 1
    state[r0:r1 + 1, [c0, c1]] = 1
    state[r0:r1 + 1, 90:92] = 1                        # a 2-pixel partition with a door
    state[60:78, 90:92] = 0
    state[r0 + 1:r0 + 40, 130] = 1                     # a one-pixel wall sticking into the room
    state[70, c1] = 0                                  # a window pixel and the rays seen through it
    state[69:72, c1 + 1:] = 0
    state[100:110, 40:50] = -1
    state[r0 - 3:r0 + 1, 40:60] = 0                    # an open door to space the log never mapped
    return state, GridSpec(0.05, -3.0, 2.0, 180, 140)


@pytest.fixture
def log_like_yaml(tmp_path):
    state, spec = _log_like_map()
    return write_ros_map(tmp_path / "log_like", state, spec)[0]


def test_imported_ground_truth_is_the_maps(log_like_yaml):
    env = gym.make("PSlam/Office-Explore-v0", world=str(log_like_yaml),
                   config={"slam": "oracle", "prediction": False})
    _, info = env.reset(seed=0)
    u = env.unwrapped
    spec = u.eval_spec
    known = u.sim.world.known_raster(spec)
    m = read_ros_map(log_like_yaml)
    rc = m.spec.world_to_cell(spec.cell_to_world(np.argwhere(u.reachable)))
    assert (m.state[rc[:, 0], rc[:, 1]] == 0).all()       # the reachable floor is the map's known floor
    assert (u.truth[u.reachable] == 0).all()              # ... and all of it is scored floor
    assert (u.truth[~known] == -1).all()
    assert u.reachable.sum() * spec.cell_area == pytest.approx(7.0 * 5.0, rel=0.2)
    assert info["coverage_correct"] <= info["coverage"] + 1e-9 < 0.7   # nothing unseen counts as right


def test_full_exploration_of_an_imported_map_is_scored_correct(log_like_yaml):
    env = gym.make("PSlam/Office-Explore-v0", world=str(log_like_yaml),
                   config={"slam": "oracle", "prediction": False})
    res = run_exploration(env, "frontier", seed=0, max_steps=600)
    assert res.coverage_correct[0] < 0.5                   # not "85 % right" before moving
    assert res.coverage_correct[-1] >= 0.9, res.coverage_correct[-1]


def _map_yaml(tmp_path, extra: str, shape=(20, 20)):
    cv2.imwrite(str(tmp_path / "m.pgm"), np.full(shape, 254, np.uint8))
    p = tmp_path / "m.yaml"
    p.write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n" + extra)
    return p


def test_swapped_thresholds_name_the_field(tmp_path):
    p = _map_yaml(tmp_path, "occupied_thresh: 0.196\nfree_thresh: 0.65\n")
    with pytest.raises(MapFileError, match=r"m\.yaml: (occupied|free)_thresh"):
        read_ros_map(p)


def test_non_numeric_threshold_names_the_field(tmp_path):
    p = _map_yaml(tmp_path, "occupied_thresh: abc\n")
    with pytest.raises(MapFileError, match=r"m\.yaml: occupied_thresh"):
        read_ros_map(p)


@pytest.mark.parametrize("value", [0, 1, -1])
def test_map_smaller_than_the_robot_is_refused(tmp_path, value):
    yml, _ = write_ros_map(tmp_path / "dot", np.full((1, 1), value, np.int8), GridSpec(0.05, 0.0, 0.0, 1, 1))
    with pytest.raises(WorldFileError, match=r"dot\.yaml: poses\.start: no room for the robot: the map is 1 x 1 px"):
        load_world(yml)
