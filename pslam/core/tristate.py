"""The tri-state occupancy raster: every map the agent reasons on is one.

A tri-state raster is a 2-D integer array on a :class:`~pslam.core.geometry.GridSpec`, indexed
``[row, col]``, with :data:`OCCUPIED` (1), :data:`FREE` (0) and :data:`UNKNOWN` (-1) cells. It is
what thresholding a log-odds grid gives, what the structure predictor reads and what the
hypothesis layer stores (int8 by convention; any signed integer dtype is accepted).
"""
from __future__ import annotations

import numpy as np

from pslam.core.geometry import GridSpec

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


def downsample_tristate(tri, factor: int, spec: GridSpec | None = None, offset: tuple[int, int] = (0, 0)):
    """Coarsen a tri-state raster by an integer ``factor``: a coarse cell is occupied if any of its
    fine cells is occupied, else free if any is free, else unknown.

    ``offset`` = ``(row, col)`` fine cells dropped at the low edge before blocking (to choose the
    phase of the coarse grid). Returns ``(coarse, coarse_spec)`` (``coarse_spec`` None if ``spec``
    is None). Trailing fine cells that do not fill a block are dropped.
    """
    tri = check_tristate(tri, "tri")
    f = int(factor)
    if f < 1:
        raise ValueError(f"factor must be an integer >= 1, got {factor!r}")
    r0, c0 = (int(v) for v in offset)
    if not (0 <= r0 < max(f, 1) and 0 <= c0 < max(f, 1)):
        raise ValueError(f"offset must be in [0, factor), got {offset}")
    a = tri[r0:, c0:]
    H, W = a.shape[0] // f, a.shape[1] // f
    a = a[:H * f, :W * f]
    # per block, the max over its cells in the order unknown (-1) < free (0) < occupied (1) is
    # exactly the rule above; f*f strided slices instead of a 4-D reduction (10x faster)
    out = np.full((H, W), -1, np.int8)
    for i in range(f):
        for j in range(f):
            np.maximum(out, a[i::f, j::f], out=out)
    cs = None
    if spec is not None:
        cs = GridSpec(spec.resolution * f, spec.origin_x + c0 * spec.resolution,
                      spec.origin_y + r0 * spec.resolution, W, H)
    return out, cs
