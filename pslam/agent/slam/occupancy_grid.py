"""Log-odds occupancy grids that share unchanged data between particles (copy-on-write tiles).

Storage model
-------------
A :class:`MapStore` owns a pool of square *tiles* (``tile_size`` x ``tile_size`` cells, default 16)
and the grid geometry shared by every map built on it. An :class:`OccupancyGrid` is only a small
table of tile indices (``-1`` = never observed, no storage). ``grid.copy()`` copies the table and
bumps the tiles' reference counts; the first write to a tile whose count is > 1 copies that tile
(copy-on-write, as GMapping's ``HierarchicalArray2D`` with shared patches does). So N particles
that descend from one another hold one copy of the map they agree on plus the tiles each changed
since they split.

Each cell stores

* its **log-odds** ``l = log(p / (1 - p))`` as int8 fixed point (``LOGODDS_SCALE`` = 32 steps per
  unit, |l| < 3.97, i.e. p in [0.019, 0.981]), clamped to ``[l_min, l_max]``;
* the **mean position of the beam endpoints** that fell in it (x/y offsets in 1/64 cell and a hit
  count, packed in a uint16; the running mean stops after ``max_hits`` <= 15), as GMapping keeps:
  walls are located to sub-cell precision, free of the half-cell quantisation and erosion bias of
  cell centres;
* a **likelihood field** value (uint16): the sum, over the *occupied* cells (``l > l_field``)
  around it, of a Gaussian kernel of the distance to their mean hit (kernel centre quantised to
  1/16 cell). It is maintained incrementally: when a cell crosses ``l_field`` or its quantised mean
  moves, its kernel is removed / added (exact integer arithmetic), so scan matching reads one
  smooth value per beam (see :mod:`pslam.agent.slam.measurement_model`) instead of searching a window.

That is ``CELL_BYTES`` = 5 bytes per cell (a 16 x 16 tile: 1280 bytes), against 4 for a plain
float32 grid; sharing is what saves memory. Cells are written only when their value changes
(saturated free / occupied cells with a frozen hit mean are skipped), so re-observing known space
does not copy tiles. The pool starts at ``initial_capacity_tiles`` and doubles when a scan could
need more free tiles than it has (:meth:`MapStore.reserve`: amortised O(1) copying per tile), so its
size follows the map, not a fixed worst case. Pickling (and ``copy.deepcopy``) stores only the
tiles in use, under their own indices, plus the tables (:meth:`MapStore.__getstate__`), so an
environment shipped to a worker process costs about :meth:`MapStore.memory_bytes`.

Ray integration (:meth:`OccupancyGrid.integrate_scan`) is the inverse sensor model of Probabilistic
Robotics (table 9.2) with a Bresenham ray per beam, in one numba kernel: cells the beam passes get
``l_free`` (except the last ``hit_margin_cells`` before a hit),
the endpoint cell gets ``l_occ``; beams at or beyond the max range ("no return") and beams longer
than ``usable_range`` only clear free space, up to ``usable_range`` or the max range, whichever is
shorter; beams shorter than ``min_range`` (0 = dropout) are ignored. A cell crossed by
several beams of one scan is updated once per beam (the usual per-beam formulation).

Extent: with ``bounds`` known up front the grid is fixed (scans beyond it are clipped); otherwise it
grows by whole tiles as the robot goes (:meth:`MapStore.ensure_contains`), which never moves existing
cells. Arrays returned by the dense views are in :class:`~pslam.core.geometry.GridSpec` order
(``[row, col]``, row 0 = lowest y).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pslam.agent.slam.grid_kernels import field_kernel_table, integrate_scan_kernel, read_cells_kernel
from pslam.core.geometry import GridSpec

#: int8 log-odds steps per unit of log-odds.
LOGODDS_SCALE = 32.0
#: Bytes per cell: int8 log-odds, uint16 field, uint16 packed hit mean.
CELL_BYTES = 5


@dataclass(frozen=True)
class GridConfig:
    """Parameters of the occupancy grid and its likelihood field.

    ``l_occ`` / ``l_free``: log-odds added at a hit / along a beam. ``l_min`` / ``l_max``: clamp.
    ``l_field``: cells above it count as obstacles for the likelihood field. ``occupied_logodds`` /
    ``free_logodds``: thresholds of the tri-state view. ``field_sigma``: Gaussian sigma of the
    likelihood field in metres (kernel radius ``field_radius_sigmas * sigma + 1/2`` cells).
    ``max_hits``: hits after which a cell's mean hit position is frozen (and its tile no longer
    copied for it). ``hit_margin_cells``: a beam with a return does not clear the last k cells
    before its endpoint (the occupied band of the inverse sensor model has a thickness; clearing
    right up to the hit erodes the near face of walls seen obliquely, which biases scan matching by
    ~half a cell towards the sensor). ``bounds``: ``(xmin, ymin, xmax, ymax)`` fixed extent, or
    ``None`` to grow. ``usable_range``: beams are integrated up to this range.
    ``initial_capacity_tiles``: tiles the pool holds before its first growth (1024 tiles of 16 x 16
    cells: 1.3 MB; it doubles on demand).
    """

    resolution: float = 0.05
    tile_size: int = 16
    l_occ: float = 0.85
    l_free: float = -0.4
    l_min: float = -2.0
    l_max: float = 3.5
    l_field: float = 0.0
    occupied_logodds: float = 0.2
    free_logodds: float = -0.2
    field_sigma: float = 0.05
    field_radius_sigmas: float = 2.5
    bounds: tuple[float, float, float, float] | None = None
    min_range: float = 0.05
    usable_range: float = 15.0
    hit_margin_cells: int = 1
    max_hits: int = 5
    initial_capacity_tiles: int = 1024

    def __post_init__(self):
        if not self.resolution > 0:
            raise ValueError(f"resolution must be > 0, got {self.resolution}")
        if self.tile_size < 4 or self.tile_size & (self.tile_size - 1):
            raise ValueError(f"tile_size must be a power of two >= 4, got {self.tile_size}")
        if not (self.l_min < 0 < self.l_max):
            raise ValueError("need l_min < 0 < l_max")
        if self.l_occ <= 0 or self.l_free >= 0:
            raise ValueError("need l_occ > 0 and l_free < 0")
        if max(abs(self.l_min), abs(self.l_max)) * LOGODDS_SCALE > 127:
            raise ValueError(f"|l_min|, |l_max| must be <= {127 / LOGODDS_SCALE:.2f}")
        if not 0 <= self.max_hits <= 15:
            raise ValueError("max_hits must be in 0..15")
        if self.initial_capacity_tiles < 1:
            raise ValueError(f"initial_capacity_tiles must be >= 1, got {self.initial_capacity_tiles}")
        if self.bounds is not None:
            x0, y0, x1, y1 = self.bounds
            if not (x1 > x0 and y1 > y0):
                raise ValueError(f"bounds must be (xmin, ymin, xmax, ymax), got {self.bounds}")


class ChangeLog:
    """The cells whose class (``lut[log-odds + 128]``, e.g. the tri-state of
    :func:`~pslam.agent.map_views.tristate_lut`) one :meth:`OccupancyGrid.integrate_scan` changed:
    fine indices ``row * width + col`` of the grid as it was when the scan was integrated, up to
    ``capacity`` of them (:attr:`overflowed` says when more changed). A cell may appear twice."""

    def __init__(self, lut: np.ndarray, capacity: int = 4096):
        lut = np.ascontiguousarray(lut, np.int8)
        if lut.shape != (256,):
            raise ValueError(f"lut: expected 256 entries (log-odds -128..127), got shape {lut.shape}")
        if capacity < 1:
            raise ValueError(f"capacity: expected >= 1, got {capacity}")
        self.lut = lut
        self.cells = np.empty(int(capacity), np.int64)
        self.count = np.zeros(1, np.int64)

    @property
    def overflowed(self) -> bool:
        return int(self.count[0]) > len(self.cells)

    def indices(self) -> np.ndarray:
        """The logged fine cell indices (all of them unless :attr:`overflowed`)."""
        return self.cells[:min(int(self.count[0]), len(self.cells))]


_NO_LOG = (np.full(256, -1, np.int8), np.empty(0, np.int64), np.zeros(1, np.int64))


def _q(v: float) -> int:
    return int(round(v * LOGODDS_SCALE))


class MapStore:
    """Tile pool and geometry shared by a family of :class:`OccupancyGrid` (e.g. all particles)."""

    def __init__(self, config: GridConfig | None = None):
        self.config = config or GridConfig()
        config = self.config
        self.tile_size = config.tile_size
        self.shift = int(round(math.log2(config.tile_size)))
        self.resolution = float(config.resolution)
        self.tile_m = self.tile_size * self.resolution
        self._allocate(int(config.initial_capacity_tiles))
        sigma_cells = max(config.field_sigma / config.resolution, 0.5)
        self.ktab = field_kernel_table(sigma_cells, config.field_radius_sigmas)
        # field value of an infinite straight wall of occupied cells (centred hits), on the wall
        k0 = self.ktab[8]
        self.field_line_peak = float(((k0[:, None] * k0[None, :]) >> 6)[:, k0.shape[0] // 2].sum())
        self.max_hits = int(config.max_hits)
        self.lo_free, self.lo_occ = _q(config.l_free), _q(config.l_occ)
        self.lo_min, self.lo_max, self.lo_field = _q(config.l_min), _q(config.l_max), _q(config.l_field)
        # geometry: tile (0, 0) of the table starts at (origin_x, origin_y)
        self.version = 0
        if config.bounds is not None:
            x0, y0, x1, y1 = config.bounds
            self.origin_x = math.floor(x0 / self.tile_m) * self.tile_m
            self.origin_y = math.floor(y0 / self.tile_m) * self.tile_m
            self.tiles_w = int(math.ceil((x1 - self.origin_x) / self.tile_m - 1e-9))
            self.tiles_h = int(math.ceil((y1 - self.origin_y) / self.tile_m - 1e-9))
            self.fixed = True
        else:
            self.origin_x = self.origin_y = None
            self.tiles_w = self.tiles_h = 0
            self.fixed = False
        # offset (in tiles) of the table origin w.r.t. the first origin, for lazy re-padding
        self.off_r = self.off_c = 0

    # ---------------------------------------------------------------- geometry
    @property
    def spec(self) -> GridSpec:
        if self.origin_x is None:
            raise RuntimeError("the grid has no extent yet: call ensure_contains first")
        return GridSpec(self.resolution, self.origin_x, self.origin_y,
                        self.tiles_w * self.tile_size, self.tiles_h * self.tile_size)

    def ensure_contains(self, xmin: float, ymin: float, xmax: float, ymax: float, margin: float = 2.0):
        """Grow (by whole tiles) so that the box plus ``margin`` lies inside; no-op for fixed bounds."""
        if self.fixed:
            return
        tm = self.tile_m
        x0, y0 = xmin - margin, ymin - margin
        x1, y1 = xmax + margin, ymax + margin
        if self.origin_x is None:
            self.origin_x = math.floor(x0 / tm) * tm
            self.origin_y = math.floor(y0 / tm) * tm
            self.tiles_w = int(math.ceil((x1 - self.origin_x) / tm))
            self.tiles_h = int(math.ceil((y1 - self.origin_y) / tm))
            self.version += 1
            return
        grow_l = max(0, int(math.ceil((self.origin_x - x0) / tm - 1e-9)))
        grow_b = max(0, int(math.ceil((self.origin_y - y0) / tm - 1e-9)))
        grow_r = max(0, int(math.ceil((x1 - (self.origin_x + self.tiles_w * tm)) / tm - 1e-9)))
        grow_t = max(0, int(math.ceil((y1 - (self.origin_y + self.tiles_h * tm)) / tm - 1e-9)))
        if grow_l or grow_b or grow_r or grow_t:
            # grow a little extra so that growth is rare
            extra = 4
            grow_l = grow_l + extra if grow_l else 0
            grow_b = grow_b + extra if grow_b else 0
            grow_r = grow_r + extra if grow_r else 0
            grow_t = grow_t + extra if grow_t else 0
            self.origin_x -= grow_l * tm
            self.origin_y -= grow_b * tm
            self.off_c += grow_l
            self.off_r += grow_b
            self.tiles_w += grow_l + grow_r
            self.tiles_h += grow_b + grow_t
            self.version += 1

    # ---------------------------------------------------------------- pool
    @property
    def free_tiles(self) -> int:
        return int(self.free_top[0])

    @property
    def tiles_in_use(self) -> int:
        return len(self.refcount) - self.free_tiles

    @property
    def tile_bytes(self) -> int:
        return self.tile_size * self.tile_size * CELL_BYTES

    def memory_bytes(self) -> int:
        """Bytes of map data in use (tiles in use; tables excluded)."""
        return self.tiles_in_use * self.tile_bytes

    def _allocate(self, cap: int, ids: np.ndarray | None = None, tiles: tuple | None = None) -> None:
        """(Re)make the pool with ``cap`` tiles, all free except ``ids`` (indices < ``cap``), which get
        ``tiles`` = ``(log_odds, field, hits, refcount)`` rows, one per id."""
        t = self.tile_size
        self.pool_lo = np.zeros((cap, t, t), np.int8)
        self.pool_f = np.zeros((cap, t, t), np.uint16)
        self.pool_h = np.zeros((cap, t, t), np.uint16)
        self.refcount = np.zeros(cap, np.int32)
        if ids is not None and len(ids):
            for pool, rows in zip((self.pool_lo, self.pool_f, self.pool_h, self.refcount), tiles):
                pool[ids] = rows
        free = np.flatnonzero(self.refcount == 0).astype(np.int32)[::-1]   # popped from the end: lowest first
        self.free_stack = np.zeros(cap, np.int32)          # room for every index: released tiles are pushed
        self.free_stack[:len(free)] = free
        self.free_top = np.array([len(free)], np.int64)

    def _tiles_in_use(self) -> tuple[np.ndarray, tuple]:
        """Indices of the tiles in use and their ``(log_odds, field, hits, refcount)`` rows (copies)."""
        ids = np.flatnonzero(self.refcount > 0).astype(np.int32)
        return ids, (self.pool_lo[ids], self.pool_f[ids], self.pool_h[ids], self.refcount[ids])

    def reserve(self, n: int) -> None:
        """Make sure at least ``n`` tiles are free: grows the pool (at least doubling it, so that
        the copying is amortised O(1) per tile) when needed; tile indices do not change."""
        if self.free_tiles >= n:
            return
        cap = max(2 * len(self.refcount), self.tiles_in_use + n)
        self._allocate(cap, *self._tiles_in_use())

    # ---------------------------------------------------------------- pickling
    _POOL = ("pool_lo", "pool_f", "pool_h", "refcount", "free_stack", "free_top")

    def __getstate__(self) -> dict:
        """The state without the pool's unused tiles: tiles in use keep their indices (the grids'
        tables point at them); :meth:`__setstate__` rebuilds the pool around them."""
        state = {k: v for k, v in self.__dict__.items() if k not in self._POOL}
        state["_tiles"] = self._tiles_in_use()
        return state

    def __setstate__(self, state: dict) -> None:
        ids, tiles = state.pop("_tiles")
        self.__dict__.update(state)
        hi = int(ids.max()) + 1 if len(ids) else 0
        self._allocate(max(hi, 2 * len(ids), int(self.config.initial_capacity_tiles)), ids, tiles)

    def _retain(self, table: np.ndarray) -> None:
        ids = table[table >= 0]
        self.refcount[ids] += 1

    def _release(self, table: np.ndarray) -> None:
        ids = table[table >= 0]
        if len(ids) == 0:
            return
        self.refcount[ids] -= 1
        dead = ids[self.refcount[ids] == 0]
        if len(dead):
            top = int(self.free_top[0])
            self.free_stack[top:top + len(dead)] = dead
            self.free_top[0] = top + len(dead)

    def new_grid(self) -> OccupancyGrid:
        return OccupancyGrid(self)


class OccupancyGrid:
    """One log-odds occupancy grid (e.g. one particle's map) on a shared :class:`MapStore`.

    Cheap to :meth:`copy` (copy-on-write). Call :meth:`release` (or drop the last reference) when
    done so that its tiles can be reused.
    """

    def __init__(self, store: MapStore, _table: np.ndarray | None = None, _version: tuple | None = None):
        self.store = store
        if _table is None:
            _table = np.full((store.tiles_h, store.tiles_w), -1, np.int32)
            _version = (store.off_r, store.off_c)
        self._table = _table
        self._off = _version

    # ---------------------------------------------------------------- bookkeeping
    @property
    def config(self) -> GridConfig:
        return self.store.config

    @property
    def spec(self) -> GridSpec:
        return self.store.spec

    @property
    def table(self) -> np.ndarray:
        """The tile table, padded to the store's current extent."""
        s = self.store
        t = self._table
        if t is None:
            raise RuntimeError("grid was released")
        if t.shape != (s.tiles_h, s.tiles_w) or self._off != (s.off_r, s.off_c):
            dr, dc = s.off_r - self._off[0], s.off_c - self._off[1]
            nt = np.full((s.tiles_h, s.tiles_w), -1, np.int32)
            h, w = t.shape
            nt[dr:dr + h, dc:dc + w] = t
            self._table, self._off = nt, (s.off_r, s.off_c)
        return self._table

    def copy(self) -> OccupancyGrid:
        """A copy sharing every tile with this grid until either is written."""
        t = self.table.copy()
        self.store._retain(t)
        return OccupancyGrid(self.store, t, self._off)

    def release(self) -> None:
        """Give this grid's tiles back to the store; the grid cannot be used afterwards."""
        if self._table is not None:
            self.store._release(self._table)
            self._table = None

    def __del__(self):
        try:
            self.release()
        except Exception:
            pass

    def tile_ids(self) -> np.ndarray:
        t = self.table
        return t[t >= 0]

    def unique_tiles(self) -> int:
        """Tiles referenced only by this grid."""
        ids = self.tile_ids()
        return int(np.count_nonzero(self.store.refcount[ids] == 1))

    # ---------------------------------------------------------------- update
    def integrate_scan(self, pose, ranges, angles, max_range: float, changes: ChangeLog | None = None) -> None:
        """Integrate one range scan taken from sensor ``pose`` ``(x, y, theta)`` (world frame).

        ``ranges`` (metres; ``>= max_range`` = no return, ``< min_range`` / 0 = invalid) and
        ``angles`` (radians, CCW from the sensor heading) have one entry per beam. ``changes``:
        cleared, then logs the cells whose class the scan changed (indices in the grid as grown
        for this scan).
        """
        integrate_scan_many([self], np.asarray(pose, np.float64).reshape(1, 3), ranges, angles, max_range, changes)

    # ---------------------------------------------------------------- views
    def _dense(self, pool: np.ndarray, dtype) -> np.ndarray:
        table = self.table
        T = self.store.tile_size
        th, tw = table.shape
        out = np.zeros((th, tw, T, T), dtype)
        m = table >= 0
        out[m] = pool[table[m]]
        return out.transpose(0, 2, 1, 3).reshape(th * T, tw * T)

    def log_odds(self) -> np.ndarray:
        """Dense float32 log-odds (0 = unknown), shape ``spec.shape``."""
        return self._dense(self.store.pool_lo, np.float32) * np.float32(1.0 / LOGODDS_SCALE)

    def probability(self) -> np.ndarray:
        """Dense float32 occupancy probability (0.5 = unknown)."""
        return (1.0 / (1.0 + np.exp(-self.log_odds()))).astype(np.float32)

    def tri_state(self) -> np.ndarray:
        """Dense int8: 1 occupied, 0 free, -1 unknown (thresholds ``occupied_logodds`` / ``free_logodds``)."""
        lo = self._dense(self.store.pool_lo, np.int16)
        out = np.full(lo.shape, -1, np.int8)
        out[lo > _q(self.config.occupied_logodds)] = 1
        out[lo < _q(self.config.free_logodds)] = 0
        return out

    def occupied(self) -> np.ndarray:
        return self.tri_state() == 1

    def likelihood_field(self) -> np.ndarray:
        """Dense float32 likelihood field, normalised so a straight wall peaks at about 1."""
        return self._dense(self.store.pool_f, np.float32) / np.float32(self.store.field_line_peak)

    def observed_bounds(self) -> GridSpec:
        """Smallest sub-grid (whole tiles) holding every observed tile."""
        table = self.table
        T = self.store.tile_size
        r, c = np.nonzero(table >= 0)
        if len(r) == 0:
            return self.spec
        sp = self.spec
        return GridSpec(sp.resolution, sp.origin_x + c.min() * T * sp.resolution,
                        sp.origin_y + r.min() * T * sp.resolution,
                        int(c.max() - c.min() + 1) * T, int(r.max() - r.min() + 1) * T)

    def crop(self, arr: np.ndarray, sub: GridSpec) -> np.ndarray:
        """Cut a dense array on :attr:`spec` down to ``sub`` (a tile-aligned sub-grid)."""
        sp = self.spec
        c0 = int(round((sub.origin_x - sp.origin_x) / sp.resolution))
        r0 = int(round((sub.origin_y - sp.origin_y) / sp.resolution))
        return arr[r0:r0 + sub.height, c0:c0 + sub.width]

    def log_odds_at(self, xy) -> np.ndarray:
        """Log-odds at world points ``(N, 2)`` (0 outside / unknown)."""
        rc = self.spec.world_to_cell(np.asarray(xy, float).reshape(-1, 2))
        out = np.zeros(len(rc), np.int8)
        read_cells_kernel(self.table, self.store.pool_lo, self.store.shift,
                          np.ascontiguousarray(rc[:, 0]), np.ascontiguousarray(rc[:, 1]), out)
        return out.astype(np.float32) / LOGODDS_SCALE


def integrate_scan_many(grids, poses, ranges, angles, max_range: float, changes: ChangeLog | None = None) -> None:
    """:meth:`OccupancyGrid.integrate_scan` of one scan into each of ``grids`` (on one store) at
    its sensor pose ``poses[i]`` (``(n, 3)``, world frame), in order; the per-scan preparation is
    done once (the particle filter maps every scan into 30 grids). ``changes``: one grid only."""
    if not grids:
        return
    if changes is not None and len(grids) != 1:
        raise ValueError("a change log records one grid's changes")
    s = grids[0].store
    config = s.config
    ranges = np.ascontiguousarray(ranges, np.float64)
    angles = np.ascontiguousarray(angles, np.float64)
    reach = min(float(config.usable_range), float(ranges.max(initial=0.0)))
    # worst case tiles written a grid: all tiles within reach (+ kernel) of the sensor
    kr = (s.ktab.shape[1] // 2) * s.resolution
    nt = int(math.pi * ((reach + kr) / s.tile_m + 2) ** 2) + 16
    if changes is None:
        log = _NO_LOG
    else:
        changes.count[0] = 0
        log = (changes.lut, changes.cells, changes.count)
    mr, rmin, rmax = float(max_range), float(config.min_range), float(config.usable_range)
    margin, max_hits = int(config.hit_margin_cells), s.max_hits
    for grid, pose in zip(grids, np.asarray(poses, np.float64).reshape(-1, 3).tolist()):
        px, py, pth = pose
        s.ensure_contains(px - reach, py - reach, px + reach, py + reach)
        table = grid.table
        s.reserve(min(nt, table.size + 16))
        ok = integrate_scan_kernel(table, s.pool_lo, s.pool_f, s.pool_h, s.refcount, s.free_stack,
                                   s.free_top, s.ktab, s.shift, s.origin_x, s.origin_y, s.resolution,
                                   px, py, pth, ranges, angles, mr, rmin, rmax, s.lo_free,
                                   s.lo_occ, s.lo_min, s.lo_max, s.lo_field, margin, max_hits, *log)
        if not ok:  # cannot happen with the reserve above; kept as a guard
            raise MemoryError("map tile pool exhausted")
