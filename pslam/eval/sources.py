"""What a run's *source* argument names (``pslam slam``, ``pslam predict``, ``pslam eval``): a CARMEN
log or a world (a built-in name, a world or ROS map YAML/JSON, ``gen:N``)."""
from __future__ import annotations

from pathlib import Path

#: Names ending in one of these are CARMEN logs (plain or gzip).
LOG_SUFFIXES = (".log", ".log.gz", ".gz", ".clf")
#: Files ending in one of these are worlds (world files, ROS map YAML), never logs.
WORLD_SUFFIXES = (".yaml", ".yml", ".json")


def is_log(source: str) -> bool:
    """True when ``source`` is a CARMEN log rather than a world: ``intel`` (the Intel Research Lab
    corrected log of the data sets), a name ending in one of :data:`LOG_SUFFIXES`, or any other
    existing file that is not a world file (:data:`WORLD_SUFFIXES`)."""
    source = str(source)
    if source == "intel" or source.lower().endswith(LOG_SUFFIXES):
        return True
    p = Path(source)
    return p.is_file() and p.suffix.lower() not in WORLD_SUFFIXES
