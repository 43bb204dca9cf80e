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


def expand_sources(spec: str) -> list[str]:
    """Split a comma list of sources and expand ``gen:A-B`` seed ranges (``gen:0-2`` → ``gen:0,
    gen:1, gen:2``); ``ValueError`` for a bad range or an empty list."""
    out = []
    for item in (s.strip() for s in spec.split(",")):
        if not item:
            continue
        if item.startswith("gen:") and "-" in item[4:]:
            a, b = item[4:].split("-", 1)
            try:
                lo, hi = int(a), int(b)
            except ValueError:
                raise ValueError(f"bad seed range {item!r}: expected gen:A-B with integers") from None
            if hi < lo:
                raise ValueError(f"bad seed range {item!r}: B < A")
            out += [f"gen:{k}" for k in range(lo, hi + 1)]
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
    return simulate_run(world_of(source), lidar=None, max_steps=max_steps, progress=progress, route=route)


def world_of(source: str):
    """The ``world=`` argument of a world source: the generated office
    (:func:`~pslam.sim.world.office_generator.generate_office`) for ``gen:N``, else ``source`` itself
    (a built-in name or a world / ROS map file, loaded by the environment)."""
    if not str(source).startswith("gen:"):
        return source
    from pslam.sim.world.office_generator import generate_office
    try:
        seed = int(source[4:])
    except ValueError:
        raise ValueError(f"bad generated-office source {source!r}: expected gen:N") from None
    return generate_office(seed)
