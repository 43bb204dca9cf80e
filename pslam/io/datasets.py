"""Where the real laser logs are: ``$PSLAM_DATASETS`` or a ``shared/datasets`` folder beside the checkout.

The data sets (CARMEN logs with drifted odometry, ``*-ref.tum`` reference trajectories; see the
data sets' own README) are never copied into the repository. :func:`datasets_dir` looks, in this
order, at the ``PSLAM_DATASETS`` environment variable (a folder holding ``carmen/``), then at
``../shared/datasets`` relative to the working directory and to the folder above the installed
package (the layout of a checkout with ``shared/`` beside it).
"""
from __future__ import annotations

import functools
import os
import warnings
from pathlib import Path

ENV_VAR = "PSLAM_DATASETS"
#: The logs of the data sets' README (``carmen/NAME-corrected.log.gz``, ``-noisy``, ``-ref.tum``).
DATASET_NAMES = ("intel", "freiburg-079", "infinite-corridor", "edmonton", "belgioioso")


def _candidates() -> list[Path]:
    out = []
    if os.environ.get(ENV_VAR):
        out.append(Path(os.environ[ENV_VAR]).expanduser())
    here = Path(__file__).resolve().parents[2]          # the checkout (editable install) or site-packages
    out += [Path.cwd() / ".." / "shared" / "datasets", Path.cwd() / "shared" / "datasets",
            here / ".." / "shared" / "datasets"]
    return out


def datasets_dir() -> Path | None:
    """The data-set folder (one holding ``carmen/``), or ``None`` when none is found. A
    ``PSLAM_DATASETS`` that holds no ``carmen/`` gets a warning (once per value) before the other
    places are tried."""
    env = os.environ.get(ENV_VAR)
    if env and not (Path(env).expanduser() / "carmen").is_dir():
        _warn_env(env)
    for c in _candidates():
        if (c / "carmen").is_dir():
            return c.resolve()
    return None


@functools.cache
def _warn_env(value: str) -> None:
    warnings.warn(f"{ENV_VAR}={value} holds no carmen/ folder; looking for the data sets elsewhere", stacklevel=3)


def find_dataset(name: str) -> Path:
    """The path of ``carmen/NAME`` in the data-set folder; ``FileNotFoundError`` naming where it looked."""
    base = datasets_dir()
    if base is not None and (base / "carmen" / name).is_file():
        return base / "carmen" / name
    looked = ", ".join(str(c) for c in _candidates())
    raise FileNotFoundError(f"data set {name} not found (looked in {looked}; set {ENV_VAR} to the folder "
                            f"holding carmen/)")


def dataset_log(name: str, kind: str = "corrected") -> Path | None:
    """The data-set log ``carmen/NAME-KIND.log.gz`` (``kind``: ``corrected`` or ``noisy``):
    ``dataset_log("edmonton")`` is the Edmonton Convention Centre's corrected log. ``None`` when
    ``name`` is neither one of :data:`DATASET_NAMES` nor a log of the data-set folder;
    ``FileNotFoundError`` (naming where it looked) for one of :data:`DATASET_NAMES` not found."""
    if "/" in name or "\\" in name:
        return None
    base = datasets_dir()
    file = f"{name}-{kind}.log.gz"
    if base is not None and (base / "carmen" / file).is_file():
        return base / "carmen" / file
    return find_dataset(file) if name in DATASET_NAMES else None
