"""YAML and JSON parsing that refuses what the standard loaders silently accept, for every
human-edited file pslam reads (world files, ROS map YAML).

* **Duplicate keys**: PyYAML's ``safe_load`` and :func:`json.loads` keep the *last* of two equal
  keys in a mapping, so a second ``poses:`` or ``resolution:`` quietly replaces the first. Here a
  duplicate key is an error naming the key and, for YAML, its line.
* **Binary or non-UTF-8 text**: :func:`read_text_strict` refuses a file with NUL bytes or that
  does not decode, instead of a ``UnicodeDecodeError`` naming no file.

Errors are one-line ``ValueError`` exceptions (YAML syntax errors too, with their line and column); callers
wrap them in their format's error class with the file name (``WorldFileError``, ``MapFileError``).
"""
from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any


def read_text_strict(path: str | Path) -> str:
    """The UTF-8 text of ``path``; ``ValueError`` naming the file if it holds binary data."""
    data = Path(path).read_bytes()
    nul = data.find(b"\0", 0, 65536)
    try:
        if nul >= 0:
            raise UnicodeError
        return data.decode("utf-8")
    except UnicodeError:
        where = f"a NUL byte at offset {nul}" if nul >= 0 else "not UTF-8 text"
        raise ValueError(f"{path}: binary data ({where}), not a text file") from None


@functools.cache
def _yaml_loader():
    import yaml

    class StrictSafeLoader(yaml.SafeLoader):
        """``yaml.SafeLoader`` whose mappings refuse duplicate keys."""

    def construct_mapping(loader, node, deep=False):
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:       # the keys as written (``<<`` merges may be overridden)
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = loader.construct_object(key_node, deep=True)
            try:
                dup = key in seen
            except TypeError:           # unhashable key: the base constructor reports it
                break
            if dup:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping", node.start_mark,
                    f"found duplicate key {key!r} (first at line {seen[key].line + 1})", key_node.start_mark)
            seen[key] = key_node.start_mark
        return yaml.SafeLoader.construct_mapping(loader, node, deep)

    StrictSafeLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, construct_mapping)
    return StrictSafeLoader


def load_yaml_strict(text: str) -> Any:
    """``yaml.safe_load`` that also refuses duplicate keys; any error is a one-line ``ValueError``
    starting with the line and column (``line 4, column 3: found duplicate key 'c' (first at line 3)``)."""
    import yaml

    try:
        return yaml.load(text, Loader=_yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        raise ValueError(where + " ".join(str(e.problem or e.context or e).split())) from None
    except yaml.YAMLError as e:
        raise ValueError(" ".join(str(e).split())) from None


def load_json_strict(text: str) -> Any:
    """:func:`json.loads` that raises ``ValueError`` on a duplicate key in any object."""
    def pairs(items):
        out = {}
        for k, v in items:
            if k in out:
                raise ValueError(f"duplicate key {k!r}")
            out[k] = v
        return out

    return json.loads(text, object_pairs_hook=pairs)
