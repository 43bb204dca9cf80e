"""The tri-state occupancy raster: every map the agent reasons on is one.

A tri-state raster is a 2-D integer array on a :class:`~pslam.core.geometry.GridSpec`, indexed
``[row, col]``, with :data:`OCCUPIED` (1), :data:`FREE` (0) and :data:`UNKNOWN` (-1) cells. It is
what thresholding a log-odds grid gives, what the structure predictor reads and what the
hypothesis layer stores (int8 by convention; any signed integer dtype is accepted).
"""
from __future__ import annotations

import numpy as np

OCCUPIED = 1
FREE = 0
UNKNOWN = -1


def check_tristate(tri, name: str = "map", shape: tuple[int, int] | None = None) -> np.ndarray:
    """``tri`` as an array after checking it is a 2-D integer tri-state raster.

    Raises ``ValueError`` naming ``name`` when ``tri`` is not 2-D, not of an integer dtype, or
    (when ``shape`` is given) not of that ``(height, width)``. Values are not scanned (that
    would cost a pass over the map on every call); the array is returned as is, not copied.
    """
    tri = np.asarray(tri)
    if tri.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D tri-state raster (1/0/-1), got shape {tri.shape}")
    if tri.dtype.kind not in "iu":
        raise ValueError(f"{name}: expected an integer tri-state raster (1/0/-1), got dtype {tri.dtype}")
    if shape is not None and tri.shape != tuple(shape):
        raise ValueError(f"{name}: shape {tri.shape} does not match the grid {tuple(shape)}")
    return tri
