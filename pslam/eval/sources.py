"""What a run's *source* argument names (``pslam slam``, ``pslam predict``, ``pslam eval``): a CARMEN
log or a world (a built-in name, a world or ROS map YAML/JSON, ``gen:N``, the generated office of
seed N), and the known-pose run (:class:`~pslam.eval.prediction_runs.RunData`) of each."""
from __future__ import annotations

from pathlib import Path

#: Names ending in one of these are CARMEN logs (plain or gzip).
LOG_SUFFIXES = (".log", ".log.gz", ".gz", ".clf")
#: Files ending in one of these are worlds (world files, ROS map YAML), never logs.
WORLD_SUFFIXES = (".yaml", ".yml", ".json")


def dataset_log_name(source: str) -> Path | None:
    """The corrected data-set log a bare name stands for (``intel``, ``freiburg-079``,
    ``infinite-corridor``, ``edmonton``, ``belgioioso``, or any ``carmen/NAME-corrected.log.gz`` of
    the data-set folder: :func:`pslam.io.datasets.dataset_log`), unless a file of that name exists;
    ``FileNotFoundError`` for one of the five when the data sets are not found."""
    from pslam.io.datasets import dataset_log

    source = str(source)
    return None if Path(source).exists() else dataset_log(source)


def is_log(source: str) -> bool:
    """True when ``source`` is a CARMEN log rather than a world: the name of a corrected data-set
    log (:func:`dataset_log_name`), a name ending in one of :data:`LOG_SUFFIXES`, or any other
    existing file that is not a world file (:data:`WORLD_SUFFIXES`)."""
    source = str(source)
    from pslam.io.datasets import DATASET_NAMES

    if source.lower().endswith(LOG_SUFFIXES) or source in DATASET_NAMES or dataset_log_name(source) is not None:
        return True
    p = Path(source)
    return p.is_file() and p.suffix.lower() not in WORLD_SUFFIXES


def int_range(text: str) -> list[int]:
    """``"A-B"`` → ``[A, A+1, ..., B]`` (both ends included; a plain ``"A"`` → ``[A]``);
    ``ValueError`` when an end is not an integer or B < A. The one parser of integer ranges
    (``gen:A-B`` sources, sweep axes, ``--seeds``)."""
    a, sep, b = str(text).strip().partition("-")
    try:
        lo, hi = int(a), int(b) if sep else int(a)
    except ValueError:
        raise ValueError("an end is not an integer") from None
    if hi < lo:
        raise ValueError("empty range (B < A)")
    return list(range(lo, hi + 1))


def expand_sources(spec: str) -> list[str]:
    """Split a comma list of sources and expand ``gen:A-B`` seed ranges (``gen:0-2`` → ``gen:0,
    gen:1, gen:2``); ``ValueError`` for a bad range or an empty list."""
    out = []
    for item in (s.strip() for s in spec.split(",")):
        if not item:
            continue
        if item.startswith("gen:") and "-" in item[4:]:
            try:
                out += [f"gen:{k}" for k in int_range(item[4:])]
            except ValueError as e:
                raise ValueError(f"bad seed range {item!r}: {e}") from None
        else:
            out.append(item)
    if not out:
        raise ValueError("no source given")
    return out


def load_source(source: str, *, max_scans: int | None = None, stride: int = 1, max_steps: int = 8000,
                route: str | None = None, progress=None):
    """The known-pose :class:`~pslam.eval.prediction_runs.RunData` of ``source``: a CARMEN log
    (a path, or a data-set name such as ``intel`` or ``edmonton``: :func:`dataset_log_name`), read
    with its corrected poses (at most ``max_scans``, every ``stride``-th), or a world driven along
    ``route`` with exact sensors (at most ``max_steps``)."""
    from pslam.eval.prediction_runs import carmen_run, simulate_run

    if is_log(source):
        path = dataset_log_name(source) or Path(source)
        return carmen_run(path, max_scans=max_scans, stride=stride)
    world = world_of(source)
    if isinstance(world, str):        # a name or path, looked up first: only its absence gets this message
        from pslam.sim.world.loading import resolve_world_path

        try:
            resolve_world_path(world)
        except FileNotFoundError as e:
            from pslam.io.datasets import DATASET_NAMES
            raise FileNotFoundError(f"{e}; a source may also be a CARMEN log (a path, or a data-set name: "
                                    f"{', '.join(DATASET_NAMES)}) or gen:N, the generated office of generator "
                                    f"seed N") from None
    return simulate_run(world, lidar=None, max_steps=max_steps, progress=progress, route=route)


def generator_seed(source: str) -> int | None:
    """The generator seed N of a ``gen:N`` source (N a non-negative integer), None for any other
    source; ``ValueError`` for a malformed ``gen:`` source (``gen:x``, ``gen:-1``, ``gen:1-3``)."""
    source = str(source)
    if not source.startswith("gen:"):
        return None
    if not (source[4:].isascii() and source[4:].isdigit()):
        raise ValueError(f"bad generated-office source {source!r}: expected gen:N with N a non-negative integer")
    return int(source[4:])


def world_of(source: str):
    """The ``world=`` argument of a world source: the generated office
    (:func:`~pslam.sim.world.office_generator.generate_office`) for ``gen:N``, else ``source`` itself
    (a built-in name or a world / ROS map file, loaded by the environment)."""
    seed = generator_seed(source)
    if seed is None:
        return source
    from pslam.sim.world.office_generator import generate_office
    return generate_office(seed)
