"""Import an occupancy raster (e.g. a ROS ``map_server`` map) as static wall geometry.

Every 8-connected blob of occupied pixels becomes closed walls that run just inside the blob's
*pixel edges* (:data:`EDGE_INSET` pixel inside), so that what the lidar and the physics see is
the pixels' own extent, one-pixel walls included:

* the raster is upsampled by two (each pixel a 2 x 2 block of sub-pixels) and OpenCV traces the
  blobs with ``cv2.findContours(..., cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)``; every blob, even a
  single pixel or a one-pixel line, is then at least two sub-pixels thick, so no contour folds
  back onto itself (a contour through the *centres* of a one-pixel wall is a zero-thickness
  segment that a beam along the wall's row passes without touching);
* each contour point, the centre of a boundary sub-pixel, is moved to the matching corner of its
  pixel, pulled in by :data:`EDGE_INSET` pixel (so it still rounds to that pixel), and the points
  inside straight runs are dropped;
* an outer boundary becomes a ``filled`` wall, the boundary of a hole in a blob a ``hole`` wall
  (see :class:`~pslam.sim.world.world.Wall`); walls are listed by decreasing enclosed area, so
  that a blob lying inside another blob's hole is filled again after that hole is cleared.

With this construction ``world.occupancy_raster(spec=spec)`` reproduces the input raster exactly
(for the same ``spec``), which the tests check on random and generated maps.

Frames and units: points are in the world frame, metres, via :meth:`GridSpec.cell_to_world`
(row 0 is the lowest y, as in a ROS map whose ``origin`` is its lower-left corner).

Note for sensing: a simulated beam hits an imported wall ``EDGE_INSET`` pixel inside the edge of
the first occupied pixel it meets. Unknown map cells (``-1``) are not walls; they are simply space
without geometry (the exploration envs score only the known part of an imported map).
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pslam.core.geometry import GridSpec, Pose2D
from pslam.core.tristate import FREE
from pslam.sim.world.world import DEFAULT_CLEARANCE, DEFAULT_WALL_COLOR, Wall, World, WorldFileError

#: How far (pixels) imported walls run inside the occupied pixels' edges: < 0.5 so that every wall
#: point rounds to its own pixel when the world is rasterised at the map's grid.
EDGE_INSET = 0.01


def _contour_walls(occupied: np.ndarray, spec: GridSpec, color) -> list[Wall]:
    up = np.kron(np.ascontiguousarray(occupied, np.uint8), np.ones((2, 2), np.uint8))
    contours, hierarchy = cv2.findContours(up, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    items = []
    for i, c in enumerate(contours):
        sub = c[:, 0, :]                                   # (col, row) of boundary sub-pixels
        pix = sub // 2 + np.where(sub % 2, 0.5 - EDGE_INSET, EDGE_INSET - 0.5)   # its pixel's corner
        d_in, d_out = pix - np.roll(pix, 1, 0), np.roll(pix, -1, 0) - pix
        turn = np.abs(d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]) > 1e-12
        pix = pix[turn | ((d_in * d_out).sum(1) <= 0)]     # drop the points inside straight runs
        is_hole = hierarchy[0][i][3] >= 0
        items.append((abs(float(cv2.contourArea(c))), i, spec.cell_to_world(pix[:, ::-1]), is_hole))
    items.sort(key=lambda t: (-t[0], t[1]))  # containers before what they contain
    return [Wall(xy, tuple(int(v) for v in color), closed=True, filled=not hole, hole=hole)
            for _, _, xy, hole in items]


def _default_start(free: np.ndarray, spec: GridSpec, source: str) -> Pose2D:
    """Centre of the free cell farthest from any non-free cell, in the largest free component."""
    free_u8 = np.ascontiguousarray(free, dtype=np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(free_u8, connectivity=4)
    if n <= 1:
        raise WorldFileError(f"{source}: the map has no free cell to start from")
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    # pad with a non-free border so that the map edge counts as an obstacle
    dist = cv2.distanceTransform(np.pad(free_u8, 1), cv2.DIST_L2, 5)[1:-1, 1:-1]
    dist[labels != largest] = -1.0
    r, c = np.unravel_index(int(np.argmax(dist)), dist.shape)
    x, y = spec.cell_to_world([r, c])
    return Pose2D(float(x), float(y), 0.0)


def world_from_occupancy(occupied: np.ndarray, spec: GridSpec, name: str, start: Pose2D | None = None,
                         description: str = "", *, free: np.ndarray | None = None,
                         color=DEFAULT_WALL_COLOR, source: str | None = None) -> World:
    """A :class:`World` whose walls reproduce the occupied pixels of a raster exactly.

    Args:
        occupied: bool array ``[row, col]`` of shape ``spec.shape``, True where occupied
            (row 0 = lowest y).
        spec: the raster's geometry; the world's ``bounds`` are the raster's extent in metres.
        name: world name.
        start: the ``start`` pose (world frame, metres / radians). Default: the centre of the free
            cell with the largest distance to any non-free cell within the largest 4-connected
            free component, heading 0.
        description: free text.
        free: optional bool mask of cells known to be free (default ``~occupied``), used only
            to choose the default start (e.g. a ROS map's state 0, excluding unknown cells).
        color: RGB colour of all imported walls.
        source: name for error messages (e.g. the map file).

    The world is not validated here (see :func:`world_from_ros_map`, which does).
    """
    occupied = np.asarray(occupied, bool)
    if occupied.shape != spec.shape:
        raise ValueError(f"occupied has shape {occupied.shape}, grid spec says {spec.shape}")
    src = source or f"world '{name}'"
    walls = _contour_walls(occupied, spec, color)
    if start is None:
        start = _default_start(~occupied if free is None else (np.asarray(free, bool) & ~occupied), spec, src)
    bounds = (spec.origin_x, spec.origin_y, spec.origin_x + spec.width * spec.resolution,
              spec.origin_y + spec.height * spec.resolution)
    return World(name=name, bounds=tuple(float(b) for b in bounds), walls=walls, poses={"start": start},
                 description=description, source=source)


def world_from_ros_map(yaml_path: str | Path, clearance: float = DEFAULT_CLEARANCE) -> World:
    """Load a ROS ``map_server`` map (YAML + image) as a validated :class:`World`.

    Occupied pixels (state 1 after the map's thresholds) become walls as in
    :func:`world_from_occupancy`; the start is the most open known-free cell; the map's known
    cells become the world's :attr:`~pslam.sim.world.world.World.known` mask. Errors
    (:class:`~pslam.io.rosmap.MapFileError` for the map files, :class:`WorldFileError` for the
    resulting world, e.g. no place with ``clearance`` metres for the robot) name the file.
    """
    from pslam.io.rosmap import read_ros_map

    yaml_path = Path(yaml_path)
    m = read_ros_map(yaml_path)
    w_m, h_m = m.spec.width * m.spec.resolution, m.spec.height * m.spec.resolution
    if min(w_m, h_m) < 2.0 * clearance:
        raise WorldFileError(f"{yaml_path}: poses.start: no room for the robot: the map is {m.spec.width} x "
                             f"{m.spec.height} px ({w_m:g} m x {h_m:g} m at {m.spec.resolution:g} m/px), "
                             f"smaller than the robot ({2.0 * clearance:g} m across)")
    world = world_from_occupancy(m.occupied, m.spec, name=yaml_path.stem, free=m.state == FREE,
                                 description=f"imported from ROS map {yaml_path.name} "
                                             f"({m.spec.width}x{m.spec.height} px at {m.spec.resolution:g} m)",
                                 source=str(yaml_path))
    if (m.state < 0).any():
        world.known = (m.state >= 0, m.spec)
    return world.validate(clearance)
