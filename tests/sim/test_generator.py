"""The procedural office generator: determinism, validity, reachability, parameters; writing
world files (the built-in ones and random offices)."""
import dataclasses

import numpy as np
import pytest

from pslam.sim.world.builtin import BUILTIN, write_builtin
from pslam.sim.world.layout import CORRIDOR_COLOR
from pslam.sim.world.loading import WORLDS_DIR, load_world
from pslam.sim.world.office_generator import OfficeParams, generate_office, generate_office_layout
from pslam.sim.world.writer import world_header, write_world

CLEARANCE = 0.27


def test_same_seed_same_world():
    for seed in (0, 7):
        a, b = generate_office(seed), generate_office(seed)
        assert a.to_dict() == b.to_dict()
        assert np.array_equal(a.segments(), b.segments())
    g1, g2 = np.random.default_rng(123), np.random.default_rng(123)
    assert generate_office(g1).to_dict() == generate_office(g2).to_dict()
    # a Generator is consumed: the next world from it differs
    assert generate_office(g1).to_dict() != generate_office(np.random.default_rng(123)).to_dict()


def test_different_seeds_differ():
    worlds = [generate_office(s).to_dict() for s in range(5)]
    walls = [str(w["walls"]) for w in worlds]
    assert len(set(walls)) == 5


@pytest.mark.parametrize("seed", range(10))
def test_generated_offices_valid_and_rooms_reachable(seed):
    lay = generate_office_layout(seed)
    world = lay.world
    world.validate()
    occ, spec = world.occupancy_raster(0.05)
    free, _ = world.free_raster(spec=spec, clearance=CLEARANCE)
    assert lay.rooms
    for room in lay.rooms:
        r, c = spec.world_to_cell(np.array(room.centre))
        assert not occ[r, c] and free[r, c], f"seed {seed}: room {room.name} ({room.kind}) not reachable"
        assert room.doors, room.name
        for x1, y1, x2, y2 in room.doors:  # clear openings let the 0.53 m robot through
            assert np.hypot(x2 - x1, y2 - y1) >= 0.8
    colours = [room.color for room in lay.rooms]
    assert len(set(colours)) == len(colours) and CORRIDOR_COLOR not in colours
    r, c = spec.world_to_cell(np.array([world.start.x, world.start.y]))
    corridor = next(s for s in lay.spaces if s.name == "corridor")
    x0, y0, x1, y1 = corridor.rect
    assert x0 < world.start.x < x1 and y0 < world.start.y < y1


def test_rows_repeat_a_module():
    lay = generate_office_layout(3, params=OfficeParams(p_irregular=0.0, p_branch=0.0, rooms_per_side=(5, 5)))
    south = [s for s in lay.rooms if s.name.startswith("S")]
    sizes = {(round(s.rect[2] - s.rect[0], 6), round(s.rect[3] - s.rect[1], 6)) for s in south}
    assert len(south) == 5 and len(sizes) == 1


@pytest.mark.parametrize("kind", ["L", "T"])
def test_branch_corridors(kind):
    params = OfficeParams(p_branch=1.0, branch_kind=kind, p_irregular=0.5)
    for seed in range(3):
        lay = generate_office_layout(seed, params=params)
        assert any(s.name == "branch" for s in lay.spaces)
        assert any(s.name.startswith("BW") for s in lay.rooms)
        assert lay.unreachable_rooms() == []
        assert kind in lay.world.description


def test_params_validation():
    with pytest.raises(ValueError, match="door_width"):
        OfficeParams(door_width=0.7)
    with pytest.raises(ValueError, match="room_width"):
        OfficeParams(room_width=(5.0, 3.0))
    with pytest.raises(ValueError, match="room_width"):
        OfficeParams(room_width=(1.5, 3.0))
    with pytest.raises(ValueError, match="p_mirror"):
        OfficeParams(p_mirror=1.5)
    with pytest.raises(ValueError, match="branch_kind"):
        OfficeParams(branch_kind="X")
    with pytest.raises(ValueError, match="rooms_per_side"):
        OfficeParams(rooms_per_side=(2.5, 4))
    with pytest.raises(ValueError, match="corridor_width"):
        OfficeParams(corridor_width=0.6)
    with pytest.raises(ValueError, match="corridor_color"):
        OfficeParams(corridor_color=(300, 0, 0))
    with pytest.raises(TypeError):
        generate_office("seed")
    # lists (from YAML configs) and single values are accepted for ranges
    p = OfficeParams(room_depth=[4.0, 4.5], rooms_per_side=3)
    assert p.room_depth == (4.0, 4.5) and p.rooms_per_side == (3, 3)
    assert len([s for s in generate_office_layout(1, params=p).rooms if s.name.startswith("N")]) <= 3


def test_params_are_frozen():
    p = OfficeParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.p_branch = 1.0
    q = dataclasses.replace(p, p_branch=1.0, room_depth=[4.0, 4.5])  # replace re-runs the checks
    assert q.p_branch == 1.0 and q.room_depth == (4.0, 4.5) and p.p_branch == 0.5
    with pytest.raises(ValueError, match="p_branch"):
        dataclasses.replace(p, p_branch=2.0)


def test_write_world_with_header(tmp_path):
    world = generate_office(42)
    out = write_world(world, tmp_path / "office42.yaml", world_header(world, "how it was made"))
    text = out.read_text()
    assert text.startswith("# pslam world 'office_seed42'") and "how it was made" in text
    assert load_world(out).to_dict() == world.to_dict()
    js = write_world(world, tmp_path / "office42.json", "a header JSON cannot hold")
    assert load_world(js).to_dict() == world.to_dict()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["office42.json", "office42.yaml"]  # no temp files


def test_write_builtin_reproduces_the_package_files(tmp_path):
    paths = write_builtin(tmp_path / "b")
    assert [p.name for p in paths] == [f"{name}.yaml" for name in BUILTIN]
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == sorted(p.name for p in paths)
    for p in paths:  # byte for byte: regenerate with --write-builtin when this fails
        assert p.read_text() == (WORLDS_DIR / p.name).read_text(), p.name


def test_regenerate_worlds_cli(tmp_path, capsys):
    from pslam.cli.regenerate_worlds import main

    out = tmp_path / "office42.yaml"
    assert main(["--seed", "42", "--out", str(out)]) == 0
    assert out.read_text().startswith("# pslam world")
    assert load_world(out).to_dict() == generate_office(42).to_dict()
    assert main(["--write-builtin", "--dir", str(tmp_path / "b")]) == 0
    assert load_world(tmp_path / "b" / "office.yaml").to_dict() == load_world("office").to_dict()
    assert "wrote" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main([])
    with pytest.raises(SystemExit):
        main(["--out", str(out)])
