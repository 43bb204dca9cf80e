"""Hostile world files: no ``start`` pose, binary content, duplicate keys, walls beyond the bounds,
wrongly typed fields (world files and ROS map YAML). Each is one clear error naming the file and
the field (or key and line), printed by the CLI as one ``pslam: error:`` line, never a traceback."""
import cv2
import numpy as np
import pytest

from pslam.io.rosmap import MapFileError, read_ros_map
from pslam.sim.world.loading import load_world
from pslam.sim.world.world import WorldFileError

WORLD = """\
name: box
bounds: [0, 0, 6, 4]
poses:
  start: [1.0, 2.0, 0]
walls:
  - points: [[0, 0], [6, 0], [6, 4], [0, 4]]
    closed: true
"""


def _main(argv):
    from pslam.cli.main import main
    return main(argv)


def _cli_error(capsys, argv) -> str:
    assert _main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pslam: error: "), err     # one line, no traceback
    return err[0]


def _write(tmp_path, text, name="w.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_world_without_start_pose_names_the_file_and_field(tmp_path, capsys):
    p = _write(tmp_path, WORLD.replace("poses:\n  start: [1.0, 2.0, 0]\n", ""))
    w = load_world(p)                                    # a world may exist without poses ...
    with pytest.raises(WorldFileError, match=r"w.yaml: poses.start: required field is missing"):
        _ = w.start                                      # ... but nothing can start in it
    for cmd in (["drive", str(p), "--out", str(tmp_path / "d"), "--steps", "2", "--video-every", "0"],
                ["slam", str(p), "--out", str(tmp_path / "s"), "--particles", "2", "--max-scans", "2"]):
        msg = _cli_error(capsys, cmd)
        assert "w.yaml" in msg and "poses.start" in msg


def test_binary_world_file_names_the_file(tmp_path, capsys):
    p = tmp_path / "photo.yaml"
    p.write_bytes(b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR" + bytes(range(256)))
    with pytest.raises(WorldFileError, match=r"photo.yaml: binary data"):
        load_world(p)
    assert "photo.yaml" in _cli_error(capsys, ["drive", str(p), "--out", str(tmp_path / "d"), "--steps", "1"])
    lat = tmp_path / "latin1.yaml"
    lat.write_bytes("name: caf\xe9\n".encode("latin-1"))
    with pytest.raises(WorldFileError, match=r"latin1.yaml: binary data \(not UTF-8 text\)"):
        load_world(lat)


@pytest.mark.parametrize("text, key, line", [
    (WORLD + "name: other\n", "name", 8),                                  # top level
    (WORLD.replace("  start: [1.0, 2.0, 0]\n", "  start: [1.0, 2.0, 0]\n  start: [2, 2, 0]\n"), "start", 5),
    (WORLD.replace("    closed: true\n", "    closed: true\n    closed: false\n"), "closed", 8),
])
def test_duplicate_yaml_key_names_the_key_and_line(tmp_path, text, key, line):
    p = _write(tmp_path, text)
    with pytest.raises(WorldFileError, match=rf"w.yaml: not valid YAML: line {line}, column \d+: "
                                             rf"found duplicate key '{key}'"):
        load_world(p)


def test_duplicate_json_key_is_refused(tmp_path):
    p = _write(tmp_path, '{"name": "a", "name": "b", "bounds": [0, 0, 1, 1], "walls": []}', "w.json")
    with pytest.raises(WorldFileError, match=r"w.json: not valid JSON: duplicate key 'name'"):
        load_world(p)


def test_wall_beyond_the_bounds_names_the_wall(tmp_path):
    p = _write(tmp_path, WORLD + "  - points: [[3, 1], [7.5, 1]]\n")
    with pytest.raises(WorldFileError, match=r"w.yaml: walls\[1\].points\[1\]: \[7.5, 1.0\] is outside the bounds"):
        load_world(p)


@pytest.mark.parametrize("field, value", [
    ("name", "[1, 2]"), ("bounds", "abc"), ("description", "[1]"), ("poses", "[1, 2]"),
])
def test_wrongly_typed_world_field_names_the_field(tmp_path, field, value):
    text = "\n".join(f"{field}: {value}" if line.startswith(f"{field}:") else line for line in WORLD.splitlines())
    if f"{field}:" not in WORLD:
        text += f"\n{field}: {value}"
    if field == "poses":
        text = text.replace("  start: [1.0, 2.0, 0]\n", "")
    with pytest.raises(WorldFileError, match=rf"w.yaml: {field}: expected"):
        load_world(_write(tmp_path, text + "\n"))


def _ros_map(tmp_path, extra: str):
    img = np.full((40, 60), 254, np.uint8)
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 0
    cv2.imwrite(str(tmp_path / "m.pgm"), img)
    return _write(tmp_path, "image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n" + extra, "m.yaml")


@pytest.mark.parametrize("extra, field", [
    ("occupied_thresh: abc\n", "occupied_thresh"), ("free_thresh: [0.1]\n", "free_thresh"),
    ("occupied_thresh: 1.5\n", "occupied_thresh"), ("negate: maybe\n", "negate"),
    ("occupied_thresh: 0.1\nfree_thresh: 0.5\n", "free_thresh"), ("resolution: 0.2\n", "resolution"),
])
def test_ros_map_field_errors_name_the_field(tmp_path, capsys, extra, field):
    p = _ros_map(tmp_path, extra)
    with pytest.raises(MapFileError, match=rf"m.yaml: .*{field}"):
        read_ros_map(p)
    msg = _cli_error(capsys, ["drive", str(p), "--out", str(tmp_path / "d"), "--steps", "1"])
    assert "m.yaml" in msg and field in msg


def test_a_valid_ros_map_still_loads(tmp_path):
    w = load_world(_ros_map(tmp_path, "occupied_thresh: 0.65\nfree_thresh: 0.196\nnegate: 0\n"))
    assert w.start is not None and len(w.walls) >= 1
