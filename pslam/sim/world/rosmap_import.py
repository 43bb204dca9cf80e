"""Import an occupancy raster (e.g. a ROS ``map_server`` map) as static wall geometry.

Every 8-connected blob of occupied pixels becomes walls through its pixels' *centres*:

* OpenCV traces the blobs with ``cv2.findContours(..., cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)``
  (lossless: the simple chain approximation only drops points inside straight horizontal,
  vertical and diagonal runs, which an 8-connected line redraws exactly);
* an outer boundary becomes a ``filled`` wall, the boundary of a hole in a blob a ``hole`` wall
  (see :class:`~pslam.sim.world.world.Wall`); walls are listed by decreasing enclosed area, so
  that a blob lying inside another blob's hole is filled again after that hole is cleared;
* a contour of one pixel becomes a segment 0.4 pixel long through that pixel's centre, a contour of
  two pixels the segment joining their centres (both survive validation's zero-length check).

With this construction ``world.occupancy_raster(spec=spec)`` reproduces the input raster exactly
(for the same ``spec``), which the tests check on random and generated maps.

Frames and units: points are in the world frame, metres, via :meth:`GridSpec.cell_to_world`
(row 0 is the lowest y, as in a ROS map whose ``origin`` is its lower-left corner).

Note for sensing: the ray caster treats walls as their centre lines, and these centre lines run
through the centres of the boundary pixels, so a simulated beam hits an imported wall half a pixel
(``resolution / 2``) *inside* the first occupied pixel rather than at its edge. Unknown map cells
(``-1``) are not walls; they are simply space without geometry.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pslam.core.geometry import GridSpec, Pose2D
from pslam.core.tristate import FREE
from pslam.sim.world.world import DEFAULT_CLEARANCE, DEFAULT_WALL_COLOR, Wall, World, WorldFileError

#: Length (pixels) of the segment that stands for a single occupied pixel.
SINGLE_PIXEL_SEGMENT = 0.4


def _contour_walls(occupied: np.ndarray, spec: GridSpec, color) -> list[Wall]:
    img = np.ascontiguousarray(occupied, dtype=np.uint8)
    contours, hierarchy = cv2.findContours(img, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    items = []
    for i, c in enumerate(contours):
        pix = c[:, 0, :].astype(np.float64)  # (col, row) of boundary pixel centres
        is_hole = hierarchy is not None and hierarchy[0][i][3] >= 0
        if len(pix) == 1:
            h = SINGLE_PIXEL_SEGMENT / 2
            pix = np.array([[pix[0, 0] - h, pix[0, 1]], [pix[0, 0] + h, pix[0, 1]]])
            area, kind = -1.0, "line"
        elif len(pix) == 2:
            area, kind = -1.0, "line"
        else:
            area = abs(float(cv2.contourArea(c)))
            kind = "hole" if is_hole else "filled"
        # pixel (col, row) -> world (x, y) of the pixel centre, also for the fractional ends above
        xy = spec.cell_to_world(pix[:, ::-1])
        items.append((area, i, xy, kind))
    items.sort(key=lambda t: (-t[0], t[1]))  # containers before what they contain
    walls = []
    for _, _, xy, kind in items:
        walls.append(Wall(xy, tuple(int(v) for v in color), closed=kind != "line",
                          filled=kind == "filled", hole=kind == "hole"))
    return walls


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
    :func:`world_from_occupancy`; the start is the most open known-free cell. Errors
    (:class:`~pslam.io.rosmap.MapFileError` for the map files, :class:`WorldFileError` for the
    resulting world, e.g. no place with ``clearance`` metres for the robot) name the file.
    """
    from pslam.io.rosmap import read_ros_map

    yaml_path = Path(yaml_path)
    m = read_ros_map(yaml_path)
    world = world_from_occupancy(m.occupied, m.spec, name=yaml_path.stem, free=m.state == FREE,
                                 description=f"imported from ROS map {yaml_path.name} "
                                             f"({m.spec.width}x{m.spec.height} px at {m.spec.resolution:g} m)",
                                 source=str(yaml_path))
    return world.validate(clearance)
