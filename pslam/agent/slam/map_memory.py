"""What the particles' maps will cost in memory, estimated from their extent before any is built.

The copy-on-write store (:mod:`pslam.agent.slam.occupancy_grid`) keeps, for N particles over an
extent of ``W x H`` metres at resolution ``r`` (``C = W·H / r²`` cells, ``K = C / T²`` tiles of
``T x T`` cells):

* one tile table per particle, padded to the whole extent: ``N · K · 4`` bytes, twice during a
  resampling (the new particles' tables exist before the old ones are released);
* the tiles: at least one map's worth, ``C · CELL_BYTES`` once the extent is observed;
* the dense views that mapping, planning and the outputs read (a float32 log-odds or probability
  raster and its temporaries): :data:`DENSE_BYTES_PER_CELL` per cell;
* the tiles the particles stop sharing: after a resampling each particle copies the tiles its
  next scan writes, up to the tiles within ``scan_reach_m`` (the grid's ``usable_range``) of the
  sensor: ``N · π (reach / (T·r) + 2)² · T² · CELL_BYTES`` (the bound the store reserves per scan).

The sum is a lower bound of the worst case (particles that disagree hold more tiles), good for
refusing requests that cannot fit, not for planning a budget to the byte.
"""
from __future__ import annotations

import math

from pslam.agent.slam.occupancy_grid import CELL_BYTES
from pslam.core.resources import require_memory

#: Bytes per cell of the dense whole-map views made from the tiles (float32 view + temporaries).
DENSE_BYTES_PER_CELL = 8


def map_memory_bytes(width_m: float, height_m: float, resolution: float, particles: int = 1,
                     tile_size: int = 16, scan_reach_m: float = 15.0) -> float:
    """Estimated bytes (see the module docstring) of ``particles`` maps over ``width_m x height_m``
    metres at ``resolution`` metres per cell, whose scans write up to ``scan_reach_m`` metres away."""
    tile_m = tile_size * resolution
    tiles = float(math.ceil(width_m / tile_m)) * float(math.ceil(height_m / tile_m))
    cells = tiles * tile_size ** 2
    tables = 2.0 * particles * 4.0 * tiles
    scan_tiles = min(tiles, math.pi * (scan_reach_m / tile_m + 2.0) ** 2)
    diverged = particles * scan_tiles * tile_size ** 2 * CELL_BYTES
    return tables + diverged + cells * (CELL_BYTES + DENSE_BYTES_PER_CELL)


def check_map_memory(bounds, resolution: float, particles: int, change: str, scan_reach_m: float = 15.0,
                     extra_bytes: float = 0.0, available: int | None = None) -> None:
    """Raise :class:`~pslam.core.resources.ResourceLimitError` (a ``ValueError``) naming ``change``
    when the maps of ``particles`` particles over ``bounds`` ``(xmin, ymin, xmax, ymax)`` (m) at
    ``resolution`` (m), plus ``extra_bytes`` the caller needs beside them, exceed the free memory
    (``available`` bytes, default: the system's)."""
    w, h = float(bounds[2] - bounds[0]), float(bounds[3] - bounds[1])
    need = map_memory_bytes(w, h, resolution, particles, scan_reach_m=scan_reach_m) + extra_bytes
    require_memory(need, f"a {resolution:g} m map of {w:.0f} m x {h:.0f} m with {particles} particle"
                         f"{'s' if particles != 1 else ''}", change, available=available)
