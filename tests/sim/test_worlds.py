"""Built-in worlds, world-file validation errors and save/load round trips."""
import json

import numpy as np
import pytest

from pslam.core.geometry import Pose2D
from pslam.sim.world.builtin import l_corridor_layout, office_layout
from pslam.sim.world.loading import load_world
from pslam.sim.world.world import Wall, World, WorldFileError, world_from_dict

CLEARANCE = 0.27


def _cell(spec, x, y):
    r, c = spec.world_to_cell(np.array([x, y]))
    return int(r), int(c)


@pytest.mark.parametrize("name, layout", [("office", office_layout), ("l_corridor", l_corridor_layout)])
def test_builtin_loads_validates_and_is_up_to_date(name, layout):
    world = load_world(name)
    assert world.name == name and "start" in world.poses
    world.validate()
    # the file is what the builder produces (regenerate with --write-builtin otherwise)
    assert world.to_dict() == layout().world.to_dict()
    x0, y0, x1, y1 = world.bounds
    seg = world.segments()
    assert seg[:, [0, 2]].min() > x0 and seg[:, [0, 2]].max() < x1
    assert seg[:, [1, 3]].min() > y0 and seg[:, [1, 3]].max() < y1


def test_office_size_and_unreachable_wing():
    world = load_world("office")
    lay = office_layout()
    x0, y0, x1, y1 = world.bounds
    assert 28 <= x1 - x0 <= 36 and 18 <= y1 - y0 <= 24  # "about 30 m x 20 m"
    occ, spec = world.occupancy_raster(0.05)
    free, _ = world.free_raster(spec=spec, clearance=CLEARANCE)
    wing = [s for s in lay.rooms if not s.reachable]
    main = [s for s in lay.rooms if s.reachable]
    assert len(wing) >= 4 and len(main) >= 8
    for s in main:
        r, c = _cell(spec, *s.centre)
        assert free[r, c], f"{s.name} should be reachable"
    for s in wing:
        r, c = _cell(spec, *s.centre)
        assert not occ[r, c], f"{s.name}: its floor must exist"
        assert not free[r, c], f"{s.name} must not be reachable from start"
    # the wing uses the main rows' module (4 m x 5 m)
    dims = {tuple(sorted((round(s.rect[2] - s.rect[0], 3), round(s.rect[3] - s.rect[1], 3)))) for s in wing}
    assert dims == {(4.0, 5.0)}
    # ... and its floor is one connected area: from inside the wing every wing room is reachable
    wc = next(s for s in lay.spaces if s.name == "wing_corridor")
    probe = World(world.name, world.bounds, world.walls, {"start": Pose2D(*wc.centre)})
    wing_free, _ = probe.free_raster(spec=spec, clearance=CLEARANCE)
    assert all(wing_free[_cell(spec, *s.centre)] for s in wing)
    assert not wing_free[_cell(spec, world.start.x, world.start.y)]


def test_office_wing_is_seen_through_the_posts_but_not_reachable():
    from pslam.sim.lidar import RayCaster

    world = load_world("office")
    occ, spec = world.occupancy_raster(0.05)
    # a ray along the corridor's centre line between posts reaches the wing corridor's far wall (x = 26)
    caster = RayCaster(world.segments())
    ranges, _ = caster.cast(np.array([22.0, 9.75]), np.array([0.0]))
    assert 3.9 < ranges[0] < 4.05, ranges
    # ... but the floor the robot can reach stops at the posts
    reach, _ = world.reachable_floor(spec=spec)
    leaky, _ = world.free_raster(spec=spec)          # without clearance the flood leaks through the gaps
    wing_corridor = _cell(spec, 25.0, 3.0)
    assert leaky[wing_corridor] and not reach[wing_corridor]
    assert reach[_cell(spec, 23.6, 10.0)] and reach[_cell(spec, 0.1, 4.1)]   # up to the posts, room corners
    assert not reach[_cell(spec, 24.2, 10.0)]


def test_office_rooms_have_distinct_colours():
    lay = office_layout()
    colours = [s.color for s in lay.rooms]
    assert len(set(colours)) == len(colours)
    assert all(len(set(c)) > 1 for c in colours)  # not grey


def test_l_corridor_poses_mutually_reachable():
    world = load_world("l_corridor")
    assert {"A", "B", "C", "start"} <= set(world.poses)
    assert world.poses["A"] == world.start
    a, b, c = (world.poses[k] for k in "ABC")
    assert a.distance_to(b) == pytest.approx(18.0) and b.distance_to(c) == pytest.approx(13.0)
    spec = world.grid_spec(0.05, margin=0.1)
    for name in "ABC":
        p = world.poses[name]
        probe = World(world.name, world.bounds, world.walls, {"start": p})
        free, _ = probe.free_raster(spec=spec, clearance=CLEARANCE)
        for other in "ABC":
            q = world.poses[other]
            assert free[_cell(spec, q.x, q.y)], f"{other} not reachable from {name}"
    x0, y0, x1, y1 = world.bounds
    assert 20 <= x1 - x0 <= 24 and 15 <= y1 - y0 <= 19


# ---------------------------------------------------------------------- validation errors
GOOD = {
    "name": "box",
    "bounds": [0, 0, 10, 10],
    "poses": {"start": [5, 5, 90]},
    "walls": [{"points": [[1, 1], [9, 1], [9, 9], [1, 9]], "closed": True, "color": [200, 10, 10]}],
}


def _write_yaml(tmp_path, d, name="w.yaml"):
    import yaml
    p = tmp_path / name
    p.write_text(yaml.safe_dump(d) if not isinstance(d, str) else d)
    return p


def _bad(tmp_path, mutate):
    d = json.loads(json.dumps(GOOD))
    mutate(d)
    p = _write_yaml(tmp_path, d, "bad_world.yaml")
    with pytest.raises(WorldFileError) as e:
        load_world(p)
    msg = str(e.value)
    assert "bad_world.yaml" in msg
    return msg


def test_good_world_loads(tmp_path):
    w = load_world(_write_yaml(tmp_path, GOOD))
    assert w.start == Pose2D(5, 5, np.pi / 2) and len(w.segments()) == 4


def test_error_bad_number(tmp_path):
    msg = _bad(tmp_path, lambda d: d["bounds"].__setitem__(1, "zero"))
    assert "bounds[1]" in msg and "number" in msg


def test_error_zero_length_wall(tmp_path):
    msg = _bad(tmp_path, lambda d: d["walls"].append({"points": [[2, 2], [2, 2]]}))
    assert "walls[1].points[0]" in msg and "zero-length" in msg


def test_error_start_inside_wall(tmp_path):
    msg = _bad(tmp_path, lambda d: d["poses"].__setitem__("start", [1.1, 5, 0]))
    assert "poses.start" in msg and "inside a wall" in msg


def test_error_start_inside_filled_wall(tmp_path):
    def mutate(d):
        d["walls"].append({"points": [[3, 3], [7, 3], [7, 7], [3, 7]], "filled": True})
    msg = _bad(tmp_path, mutate)
    assert "poses.start" in msg and "inside filled walls[1]" in msg


def test_start_inside_hole_of_filled_wall_is_free(tmp_path):
    d = json.loads(json.dumps(GOOD))
    d["walls"] += [{"points": [[2, 2], [8, 2], [8, 8], [2, 8]], "filled": True},
                   {"points": [[3, 3], [7, 3], [7, 7], [3, 7]], "hole": True, "closed": True}]
    w = load_world(_write_yaml(tmp_path, d))
    occ, spec = w.occupancy_raster(0.1)
    assert not occ[_cell(spec, 5, 5)] and occ[_cell(spec, 2.5, 5)] and occ[_cell(spec, 3, 5)]
    assert w.free_raster(spec=spec)[0][_cell(spec, 6, 6)]


def test_error_filled_hole(tmp_path):
    msg = _bad(tmp_path, lambda d: d["walls"][0].update(filled=True, hole=True))
    assert "walls[0].hole" in msg


def test_error_start_outside_bounds(tmp_path):
    msg = _bad(tmp_path, lambda d: d["poses"].__setitem__("start", [12, 5, 0]))
    assert "poses.start" in msg and "outside the bounds" in msg


def test_error_unknown_field(tmp_path):
    msg = _bad(tmp_path, lambda d: d.__setitem__("colour", "red"))
    assert "colour" in msg and "unknown field" in msg
    msg = _bad(tmp_path, lambda d: d["walls"][0].__setitem__("thickness", 0.1))
    assert "walls[0].thickness" in msg and "unknown field" in msg


def test_error_malformed_yaml(tmp_path):
    p = _write_yaml(tmp_path, "name: box\nbounds: [0, 0, 10, 10\nwalls: []\n", "broken.yaml")
    with pytest.raises(WorldFileError) as e:
        load_world(p)
    assert "broken.yaml" in str(e.value) and "YAML" in str(e.value)


def test_error_missing_field_and_dict_source():
    d = {k: v for k, v in GOOD.items() if k != "walls"}
    with pytest.raises(WorldFileError, match="my_source: walls: required field is missing"):
        world_from_dict(d, source="my_source")


# ---------------------------------------------------------------------- round trips
@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_save_load_round_trip(tmp_path, suffix):
    world = load_world("l_corridor")
    world.routes = {}          # the block below closes the corridor that the routes run along
    world.walls.append(Wall(np.array([[3.0, 0.5], [4.0, 0.5], [4.0, 1.5]]), (1, 2, 3), filled=True))
    world.walls.append(Wall(np.array([[3.4, 0.8], [3.8, 0.8], [3.8, 1.2]]), (1, 2, 3), closed=True, hole=True))
    path = world.save(tmp_path / f"copy{suffix}")
    back = load_world(path)
    assert back.to_dict() == world.to_dict()
    assert back.source == str(path)
    occ_a, spec = world.occupancy_raster(0.05)
    occ_b, _ = back.occupancy_raster(spec=spec)
    assert np.array_equal(occ_a, occ_b)
    assert np.array_equal(back.segment_colors(), world.segment_colors())
