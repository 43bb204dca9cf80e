"""Sweep specs: a YAML file naming a task, the axes of its grid and an output folder.

.. code-block:: yaml

    task: explore                 # hitrate | explore | filters | evaluate (pslam.experiments.tasks)
    out: out/sweeps/explore       # output folder (results.jsonl, table.md, plot.png)
    axes:                         # every combination is one cell, in this order
      world: [office, gen:0-2]    # gen:A-B expands to gen:A ... gen:B
      explorer: [frontier, prediction-aware]
      seed: 0-1                   # a list, or A-B for integers
      predictor.psi_threshold: [0.7, 0.8]   # a PredictorConfig override
    set:                          # the same for every cell
      particles: 10
      max_steps: 400
      env.predict_every: 5        # an explore-env config override (env.sim.KEY: the simulator's)
    plot: {x: predictor.psi_threshold, y: travel_to_85_combined_m}   # optional

Keys of ``axes`` and ``set`` are a task's cell fields (:data:`pslam.experiments.tasks.TASKS`) or
dotted paths into its ``predictor`` / ``env`` dicts; ``worlds``, ``sources``, ``seeds``,
``explorers`` and ``filters`` are accepted for their singular. Everything is checked before
anything runs (:func:`parse_spec`): an unknown task, axis or override key, an empty axis or range,
a value of the wrong type: one :class:`SpecError` naming the key.

A cell is the task's full field dict, defaults filled in, and its key hashes all of it: a cell
means the same run wherever and whenever its key is seen, so a resume never mistakes an old
result for a new one (the price: a changed default in a later pslam gives new keys, and the
affected cells run again).
"""
from __future__ import annotations

import copy
import hashlib
import itertools
from dataclasses import dataclass
from pathlib import Path

from pslam.experiments.tasks import TASKS, Task, check_cell
from pslam.io.json_out import to_json

#: Plural spellings accepted for a field.
ALIASES = {"worlds": "world", "sources": "world", "source": "world", "seeds": "seed", "explorers": "explorer",
           "filters": "filter"}
#: The top-level keys of a spec.
SPEC_KEYS = ("task", "out", "axes", "set", "plot", "description")


class SpecError(ValueError):
    """A malformed sweep spec (a ``ValueError``: the CLI prints it as one line)."""


@dataclass(frozen=True)
class Cell:
    """One grid point: ``cell`` (the full plain-data description the worker runs), ``point``
    (axis → value, for tables) and ``key`` (:func:`cell_key`)."""

    key: str
    cell: dict
    point: dict


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked spec: ``raw`` (as read, recorded in the results), ``task``, ``axes``
    (key → list of values, expanded), ``fixed`` (the ``set`` block), ``out``, ``plot`` (x axis, y
    metric; x None: no axis, no plot)."""

    raw: dict
    task: Task
    axes: dict
    fixed: dict
    out: Path | None
    plot: tuple[str | None, str]

    def cells(self) -> list[Cell]:
        """The grid: every combination of the axes (the first axis varies slowest)."""
        out = []
        keys = list(self.axes)
        for values in itertools.product(*(self.axes[k] for k in keys)):
            point = dict(zip(keys, values))
            cell = build_cell(self.task, {**self.fixed, **point})
            out.append(Cell(cell_key(self.task.name, cell), cell, point))
        return out


def cell_key(task: str, cell: dict) -> str:
    """A cell's identity: the first 12 hex digits of the SHA-256 of its canonical JSON (sorted
    keys) with the task name; the same description gives the same key on every machine."""
    text = to_json({"task": task, "cell": cell}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def build_cell(task: Task, values: dict) -> dict:
    """The task's defaults with ``values`` (field or dotted ``predictor.KEY`` / ``env.a.b``) set."""
    cell = copy.deepcopy(task.fields)
    for key, value in values.items():
        head, *rest = key.split(".")
        if not rest:
            cell[head] = copy.deepcopy(value)
            continue
        node = cell[head]
        for part in rest[:-1]:
            node = node.setdefault(part, {})
        node[rest[-1]] = copy.deepcopy(value)
    return cell


def _field(task: Task, key: str, where: str) -> str:
    """The canonical spelling of an axis / set key, or :class:`SpecError`."""
    if not isinstance(key, str) or not key:
        raise SpecError(f"{where}: keys must be non-empty strings, got {key!r}")
    head, dot, rest = key.partition(".")
    head = ALIASES.get(head, head)
    if head not in task.fields:
        raise SpecError(f"{where}.{key}: unknown axis of a {task.name} sweep (known: {', '.join(task.fields)}, "
                        f"or predictor.KEY / env.KEY where the task has them)")
    if dot and not isinstance(task.fields[head], dict):
        raise SpecError(f"{where}.{key}: {head} is not a dict of overrides")
    if dot and not rest:
        raise SpecError(f"{where}.{key}: empty override key")
    return head + dot + rest


def _int_range(text: str, where: str) -> list[int]:
    from pslam.eval.sources import int_range

    try:
        return int_range(text)
    except ValueError as e:
        raise SpecError(f"{where}: bad integer range {text!r}: {e}; give A-B or a list") from None


def _values(key: str, value, where: str) -> list:
    """An axis' values: a list (``gen:A-B`` entries expanded for ``world``), a comma string of
    worlds, or ``A-B`` for an integer field; never empty."""
    from pslam.eval.sources import expand_sources

    if key == "world" and isinstance(value, (str, list)):
        items = value.split(",") if isinstance(value, str) else value
        try:
            value = [w for item in items for w in (expand_sources(item) if isinstance(item, str) else [item])]
        except ValueError as e:
            raise SpecError(f"{where}: {e}") from None
    elif isinstance(value, str) and "-" in value and value.replace("-", "").isdigit():
        value = _int_range(value, where)
    elif not isinstance(value, list):
        value = [value]
    if not value:
        raise SpecError(f"{where}: empty axis (give at least one value)")
    return value


def parse_spec(data: dict, source: str = "spec") -> SweepSpec:
    """Check a spec's ``data`` (as loaded from YAML) and return it parsed; :class:`SpecError`
    (its message starts with ``source``) for the first problem found."""
    if not isinstance(data, dict):
        raise SpecError(f"{source}: expected a mapping with task, axes, set, out, got {type(data).__name__}")
    for key in data:
        if key not in SPEC_KEYS:
            raise SpecError(f"{source}: {key}: unknown key (known: {', '.join(SPEC_KEYS)})")
    name = data.get("task")
    if name not in TASKS:
        raise SpecError(f"{source}: task: {name!r} is not one of {', '.join(TASKS)}")
    task = TASKS[name]
    for block in ("axes", "set"):
        if not isinstance(data.get(block) or {}, dict):
            raise SpecError(f"{source}: {block}: expected a mapping of KEY: VALUE")
    axes = {}
    for key, value in (data.get("axes") or {}).items():
        k = _field(task, key, f"{source}: axes")
        if k in axes:
            raise SpecError(f"{source}: axes.{key}: given twice")
        axes[k] = _values(k.split(".")[0], value, f"{source}: axes.{key}")
    fixed = {}
    for key, value in (data.get("set") or {}).items():
        k = _field(task, key, f"{source}: set")
        if k in axes:
            raise SpecError(f"{source}: set.{key}: also an axis")
        fixed[k] = value
    for key, values in axes.items():               # every value on its own, then one whole cell
        for v in values:
            _check(task, {**fixed, key: v}, f"{source}: axes")
    _check(task, fixed, f"{source}: set")
    plot = data.get("plot") or {}
    if (not isinstance(plot, dict) or set(plot) - {"x", "y"}
            or not all(isinstance(v, str) for v in plot.values() if v is not None)):
        raise SpecError(f"{source}: plot: expected {{x: AXIS, y: METRIC}}, got {plot!r}")
    numeric = [k for k, vs in axes.items() if len(vs) > 1 and all(isinstance(v, (int, float)) for v in vs)]
    x = plot.get("x") or (numeric[0] if numeric else next(iter(axes), None))
    if x is not None:
        x = _field(task, x, f"{source}: plot.x")
        if x not in axes:
            raise SpecError(f"{source}: plot.x: {x!r} is not an axis (axes: {', '.join(axes) or 'none'})")
    out = data.get("out")
    if out is not None and not isinstance(out, str):
        raise SpecError(f"{source}: out: expected a folder path, got {out!r}")
    return SweepSpec(data, task, axes, fixed, Path(out) if out else None, (x, plot.get("y") or task.headline[0]))


def _check(task: Task, values: dict, where: str) -> None:
    try:
        check_cell(task, build_cell(task, values), "cell")
    except ValueError as e:
        raise SpecError(f"{where}: {e}") from None


def load_spec(path: str | Path) -> SweepSpec:
    """Read and :func:`parse_spec` a YAML spec file (duplicate keys refused:
    :func:`pslam.io.strict_parse.load_yaml_strict`)."""
    from pslam.io.strict_parse import load_yaml_strict, read_text_strict

    path = Path(path)
    if not path.is_file():
        raise SpecError(f"{path}: {'is a folder, not a file' if path.is_dir() else 'no such file'}")
    try:
        text = read_text_strict(path)           # ValueError naming the file for binary data
    except ValueError as e:
        raise SpecError(str(e)) from None
    try:
        data = load_yaml_strict(text)
    except ValueError as e:                     # YAML syntax or a duplicate key: one line
        raise SpecError(f"{path}: not valid YAML: {e}") from None
    return parse_spec(data, str(path))
