"""Finding and loading a world: a built-in name, a world YAML/JSON file or a ROS map_server YAML.

The built-in world files ship as package data of :mod:`pslam.sim.world` (``data/*.yaml``) and
are found through :mod:`importlib.resources`, the same way from a wheel, an sdist or an editable
install. World files are parsed strictly (:mod:`pslam.io.strict_parse`): a binary file, or a
duplicate key in any mapping, is a :class:`WorldFileError` naming the file (and the key and line).
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

from pslam.io.strict_parse import load_json_strict, load_yaml_strict, read_text_strict
from pslam.sim.world.rosmap_import import world_from_ros_map
from pslam.sim.world.world import DEFAULT_CLEARANCE, World, WorldFileError, world_from_dict

#: Folder of the built-in world files (``office.yaml``, ``l_corridor.yaml``).
WORLDS_DIR = Path(str(resources.files("pslam.sim.world") / "data"))


def builtin_worlds() -> list[str]:
    """Names of the built-in worlds, sorted."""
    return sorted(q.stem for q in WORLDS_DIR.glob("*.yaml"))


def resolve_world_path(name_or_path: str | Path) -> Path:
    """A built-in world name (``office``, ``l_corridor``) or a path, as an existing file path."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    for cand in (WORLDS_DIR / f"{name_or_path}.yaml", WORLDS_DIR / f"{name_or_path}.json",
                 WORLDS_DIR / str(name_or_path)):
        if cand.is_file():
            return cand
    builtin = builtin_worlds()
    raise FileNotFoundError(f"no world file or built-in world named {str(name_or_path)!r} "
                            f"(built-in: {', '.join(builtin) or 'none'})")


def load_world(name_or_path: str | Path, clearance: float = DEFAULT_CLEARANCE) -> World:
    """Load and validate a world: a built-in name, a world YAML/JSON file or a ROS map YAML."""
    path = resolve_world_path(name_or_path)
    try:
        text = read_text_strict(path)
    except ValueError as e:
        raise WorldFileError(f"{e} (expected a world YAML/JSON or a ROS map YAML)") from None
    try:  # duplicate keys refused; parser errors carry line numbers: keep them, name the file
        d = load_json_strict(text) if path.suffix == ".json" else load_yaml_strict(text)
    except ValueError as e:
        raise WorldFileError(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'YAML'}: {e}") from None
    if isinstance(d, dict) and "image" in d and "resolution" in d:
        return world_from_ros_map(path, clearance=clearance)
    return world_from_dict(d, source=str(path), clearance=clearance)
