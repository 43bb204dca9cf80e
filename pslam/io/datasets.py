"""Where the real laser logs are: ``$PSLAM_DATASETS`` or a ``shared/datasets`` folder beside the checkout.

The data sets (CARMEN logs with drifted odometry, ``*-ref.tum`` reference trajectories; see the
data sets' own README) are never copied into the repository. :func:`datasets_dir` looks, in this
order, at the ``PSLAM_DATASETS`` environment variable (a folder holding ``carmen/``), then at
``../shared/datasets`` relative to the working directory and to the folder above the installed
package (the layout of a checkout with ``shared/`` beside it).
"""
from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "PSLAM_DATASETS"


def _candidates() -> list[Path]:
    out = []
    if os.environ.get(ENV_VAR):
        out.append(Path(os.environ[ENV_VAR]).expanduser())
    here = Path(__file__).resolve().parents[2]          # the checkout (editable install) or site-packages
    out += [Path.cwd() / ".." / "shared" / "datasets", Path.cwd() / "shared" / "datasets",
            here / ".." / "shared" / "datasets"]
    return out


def datasets_dir() -> Path | None:
    """The data-set folder (one holding ``carmen/``), or ``None`` when none is found."""
    for c in _candidates():
        if (c / "carmen").is_dir():
            return c.resolve()
    return None


def find_dataset(name: str) -> Path:
    """The path of ``carmen/NAME`` in the data-set folder; ``FileNotFoundError`` naming where it looked."""
    base = datasets_dir()
    if base is not None and (base / "carmen" / name).is_file():
        return base / "carmen" / name
    looked = ", ".join(str(c) for c in _candidates())
    raise FileNotFoundError(f"data set {name} not found (looked in {looked}; set {ENV_VAR} to the folder "
                            f"holding carmen/)")
