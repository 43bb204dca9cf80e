"""ROS map import: occupied pixels -> wall geometry that rasterises back exactly."""
import cv2
import numpy as np
import pytest

from pslam.core.geometry import GridSpec, Pose2D
from pslam.io.rosmap import MapFileError, read_ros_map, write_ros_map
from pslam.sim.world.loading import load_world
from pslam.sim.world.office_generator import generate_office
from pslam.sim.world.rosmap_import import world_from_occupancy, world_from_ros_map
from pslam.sim.world.world import World, WorldFileError


def _drawn_map():
    """A 120 x 160 px map at 5 cm: building outline with rooms and doors, odd bits, nested holes."""
    occ = np.zeros((120, 160), bool)
    occ[5, 5:155] = occ[114, 5:155] = True          # outer walls, 1 px thick
    occ[5:115, 5] = occ[5:115, 154] = True
    occ[60, 5:70] = True                            # inner wall with a door gap
    occ[60, 90:155] = True
    occ[60:115, 100:102] = True                     # 2 px thick partition
    occ[20:40, 20:50] = True                        # solid block
    occ[80:100, 30:60] = True                       # a ring with a hole ...
    occ[84:96, 34:56] = False
    occ[88:92, 42:46] = True                        # ... and a blob inside the hole
    occ[30, 120] = True                             # single pixels
    occ[0, 0] = occ[119, 159] = True                # (also on the map's edge)
    occ[45, 130:132] = True                         # two-pixel blob
    img = np.zeros(occ.shape, np.uint8)
    cv2.line(img, (110, 15), (140, 45), 1, 1, cv2.LINE_8)   # diagonal 1-px line
    cv2.line(img, (60, 70), (75, 110), 1, 1, cv2.LINE_8)    # steep 1-px line
    occ |= img.astype(bool)
    return occ


def test_ros_map_import_reproduces_raster(tmp_path):
    occ = _drawn_map()
    spec = GridSpec(0.05, -2.35, 1.2, occ.shape[1], occ.shape[0])
    state = np.where(occ, 1, 0).astype(np.int8)
    state[100:110, 120:140] = -1                    # unknown cells are not walls
    yml, _ = write_ros_map(tmp_path / "drawn", state, spec)
    world = load_world(yml)
    assert world.source == str(yml) and world.name == "drawn"
    assert any(w.hole for w in world.walls) and any(w.filled for w in world.walls)
    read_spec = read_ros_map(yml).spec
    out, _ = world.occupancy_raster(spec=read_spec)
    assert out.shape == occ.shape
    assert np.array_equal(out, occ), f"{(out != occ).sum()} pixels differ"
    # start: the most open known-free cell of the largest free component, validated
    r, c = read_spec.world_to_cell(np.array([world.start.x, world.start.y]))
    assert state[r, c] == 0
    free, _ = world.free_raster(spec=read_spec)
    assert free.sum() > 0.3 * free.size
    # the imported world (with its holes) survives a save/load round trip
    back = load_world(world.save(tmp_path / "drawn_world.yaml"))
    assert np.array_equal(back.occupancy_raster(spec=read_spec)[0], occ)


def test_random_rasters_round_trip_exactly():
    rng = np.random.default_rng(5)
    for trial in range(40):
        h, w = (int(v) for v in rng.integers(3, 60, 2))
        spec = GridSpec(float(rng.choice([0.02, 0.05, 0.1])), float(rng.uniform(-20, 20)),
                        float(rng.uniform(-20, 20)), w, h)
        if trial % 2:
            occ = rng.random((h, w)) < rng.uniform(0.2, 0.8)
        else:
            occ = cv2.GaussianBlur(rng.random((h, w)), (0, 0), 1.5) > 0.5
        if occ.all():
            continue
        world = world_from_occupancy(occ, spec, "noise")
        assert np.array_equal(world.occupancy_raster(spec=spec)[0], occ), trial
        seg = world.segments()
        assert (np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]) > 1e-6).all()


def test_single_pixel_survives_validation():
    spec = GridSpec(0.1, 0.0, 0.0, 30, 30)
    occ = np.zeros(spec.shape, bool)
    occ[3, 4] = True
    world = world_from_occupancy(occ, spec, "dot", start=Pose2D(2.0, 2.0, 0.0))
    world.validate()
    assert len(world.walls) == 1 and world.walls[0].filled     # the pixel's square
    assert np.array_equal(world.occupancy_raster(spec=spec)[0], occ)


def test_default_start_is_most_open_cell():
    spec = GridSpec(0.1, 0.0, 0.0, 60, 40)
    occ = np.zeros(spec.shape, bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True
    occ[:, 20] = True                  # two rooms: 19 x 38 px and 38 x 38 px
    world = world_from_occupancy(occ, spec, "two_rooms")
    x, y = world.start.x, world.start.y
    assert 2.1 < x < 5.9 and 0.1 < y < 3.9   # the larger room
    assert abs(x - 4.05) < 0.3 and abs(y - 2.0) < 0.3
    world.validate()


def test_generated_office_raster_round_trips(tmp_path):
    office = generate_office(4)
    occ, spec = office.occupancy_raster(0.05)
    world = world_from_occupancy(occ, spec, "office4", start=office.start)
    assert np.array_equal(world.occupancy_raster(spec=spec)[0], occ)
    yml, _ = write_ros_map(tmp_path / "office4", occ, spec)
    imported = load_world(yml)
    spec2 = read_ros_map(yml).spec
    assert np.array_equal(imported.occupancy_raster(spec=spec2)[0], occ)
    # the imported start (most open free cell) lies inside the building, reachable from its start
    r, c = spec.world_to_cell(np.array([imported.start.x, imported.start.y]))
    assert office.free_raster(spec=spec, clearance=0.27)[0][r, c]


def _map_files(tmp_path, yaml_text, image=True):
    if image:
        cv2.imwrite(str(tmp_path / "m.pgm"), np.full((10, 10), 254, np.uint8))
    p = tmp_path / "m.yaml"
    p.write_text(yaml_text)
    return p


def test_read_ros_map_errors_name_the_file(tmp_path):
    p = _map_files(tmp_path, "image: m.pgm\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFileError, match=r"m\.yaml: resolution: required field is missing"):
        read_ros_map(p)
    p = _map_files(tmp_path, "image: m.pgm\nresolution: abc\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFileError, match=r"m\.yaml: resolution"):
        read_ros_map(p)
    (tmp_path / "bad.pgm").write_bytes(b"this is not an image")
    p = _map_files(tmp_path, "image: bad.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", image=False)
    with pytest.raises(MapFileError, match=r"m\.yaml: image: cannot read .*bad\.pgm"):
        read_ros_map(p)
    p = _map_files(tmp_path, "image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", image=False)
    with pytest.raises(MapFileError, match=r"m\.yaml: image"):
        load_world(p)


def test_import_without_room_for_the_robot_names_the_file(tmp_path):
    spec = GridSpec(0.05, 0.0, 0.0, 8, 8)
    occ = np.zeros(spec.shape, bool)
    occ[[0, -1], :] = occ[:, [0, -1]] = True   # 30 cm of free space: too small for the robot
    yml, _ = write_ros_map(tmp_path / "tiny", occ, spec)
    with pytest.raises(WorldFileError, match=r"tiny\.yaml: poses\.start"):
        world_from_ros_map(yml, clearance=0.267)
    assert isinstance(world_from_ros_map(yml, clearance=0.05), World)
