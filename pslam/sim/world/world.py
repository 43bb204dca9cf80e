"""The world model: static walls, named poses and bounds, loaded from a human-editable file.

World file format (YAML or JSON; all lengths in metres, headings in degrees)::

    name: office                     # required, a short identifier
    description: free text           # optional
    bounds: [xmin, ymin, xmax, ymax] # required, the simulated area (world frame)
    poses:                           # named poses; ``start`` (where episodes and drives begin) is
                                     # required by the environments, ``pslam drive`` and ``pslam slam``
      start: [2.0, 9.5, 0]           # [x, y, heading_deg]  (heading CCW from +x)
      A: [...]
    walls:                           # each wall is a polyline of two or more points
      - points: [[0, 0], [30, 0], [30, 20]]
        color: [180, 180, 180]       # optional RGB 0..255, seen by the lidar's colour channel
        closed: false                # optional: also join the last point to the first
        filled: false                # optional: a closed solid obstacle (interior occupied)
        hole: false                  # optional: a closed outline whose interior is cleared again
                                     # (a hole in an earlier filled wall; the outline stays a wall)
    routes:                          # optional named scripted routes: [[x, y], ...], >= 2 waypoints
      tour: [[2.0, 9.5], [6.0, 9.5], [2.0, 9.5]]

Every route waypoint must be a valid pose position (inside the bounds, clear of walls) and every
straight leg between consecutive waypoints must keep the robot's ``clearance`` from all walls,
so a waypoint follower driving the legs exactly never touches a wall.

A ROS ``map_server`` YAML (with ``image:`` and ``resolution:`` keys) is accepted wherever a world
file is and imported through :mod:`pslam.sim.world.rosmap_import`.

Every validation error is a :class:`WorldFileError` whose message starts with the file name and
the field (``office.yaml: walls[3].points[1]: ...``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pslam.core.geometry import GridSpec, Pose2D, point_segment_distance, segment_segment_distance
from pslam.io.json_out import to_json

DEFAULT_WALL_COLOR = (160, 160, 160)
#: Clearance (m) a named pose must keep from every wall: the Pioneer 3-DX swing radius.
DEFAULT_CLEARANCE = 0.267


class WorldFileError(ValueError):
    """A world file (or world dictionary) is malformed; the message names the file and field."""


@dataclass
class Wall:
    """A polyline wall: ``points`` is ``(K, 2)`` metres in the world frame, ``color`` RGB uint8.

    ``filled``: a closed solid obstacle. ``hole``: a closed outline whose interior is *free*: in
    :meth:`World.occupancy_raster` it clears what filled walls earlier in the list covered (walls
    are rasterised in list order), while its outline is still a wall. Holes exist so that imported
    occupancy maps (a wall ring around a room) can be expressed exactly; see
    :mod:`pslam.sim.world.rosmap_import`.
    """

    points: np.ndarray
    color: tuple[int, int, int] = DEFAULT_WALL_COLOR
    closed: bool = False
    filled: bool = False
    hole: bool = False

    def segments(self) -> np.ndarray:
        """The wall's straight pieces as ``(S, 4)`` rows ``[x1, y1, x2, y2]``."""
        p = np.asarray(self.points, float)
        if self.closed or self.filled or self.hole:
            p = np.vstack([p, p[:1]])
        return np.hstack([p[:-1], p[1:]])


@dataclass
class World:
    """A static 2-D world. Use :func:`load_world` to read one from a file.

    Attributes:
        name: identifier.
        bounds: ``(xmin, ymin, xmax, ymax)`` in metres, world frame.
        walls: list of :class:`Wall`.
        poses: named poses (``start`` is required for an environment), world frame.
        description: free text.
        source: file the world came from (for error messages), if any.
        routes: named scripted routes, ``name -> (W, 2)`` float waypoints (metres, world frame),
            driven leg by leg in order (e.g. by :class:`pslam.sim.drivers.WaypointFollower`).
        known: for a world imported from an occupancy map with unknown cells (a ROS map made from
            a log), ``(mask, spec)``: the map's known cells (bool ``[row, col]``) and its grid. The
            ground truth covers only them (:meth:`known_raster`): the reachable floor and the
            coverage count known floor, the exploration envs score known cells; unknown space has
            no walls but is no floor. None: everything is known. Not written by :meth:`save`.
    """

    name: str
    bounds: tuple[float, float, float, float]
    walls: list[Wall]
    poses: dict[str, Pose2D] = field(default_factory=dict)
    description: str = ""
    source: str | None = None
    routes: dict[str, np.ndarray] = field(default_factory=dict)
    known: tuple[np.ndarray, GridSpec] | None = field(default=None, repr=False, compare=False)

    # ------------------------------------------------------------------ geometry
    def segments(self) -> np.ndarray:
        """All wall pieces as ``(S, 4)`` float64 rows ``[x1, y1, x2, y2]`` (metres)."""
        if not self.walls:
            return np.zeros((0, 4))
        return np.vstack([w.segments() for w in self.walls])

    def segment_colors(self) -> np.ndarray:
        """``(S, 3)`` uint8 RGB colour of each row of :meth:`segments`."""
        if not self.walls:
            return np.zeros((0, 3), np.uint8)
        return np.vstack([np.tile(np.asarray(w.color, np.uint8), (len(w.segments()), 1)) for w in self.walls])

    @property
    def start(self) -> Pose2D:
        """The ``start`` pose; :class:`WorldFileError` naming the file if the world has none."""
        if "start" not in self.poses:
            raise WorldFileError(f"{self.source or f'world {self.name!r}'}: poses.start: required field is missing "
                                 f"(where the robot starts; poses: {', '.join(self.poses) or 'none'})")
        return self.poses["start"]

    def grid_spec(self, resolution: float = 0.05, margin: float = 0.0) -> GridSpec:
        """A :class:`GridSpec` covering the world's bounds (plus ``margin`` metres)."""
        return GridSpec.covering(*self.bounds, resolution=resolution, margin=margin)

    # ------------------------------------------------------------------ rasters
    def occupancy_raster(self, resolution: float = 0.05, spec: GridSpec | None = None) -> tuple[np.ndarray, GridSpec]:
        """Ground-truth occupancy: ``(bool array [row, col], GridSpec)``; True where a wall is.

        Each wall segment marks the cells its centre line passes through (8-connected line);
        the interior of ``filled`` walls is occupied too, and the interior of ``hole`` walls is
        cleared again (filled and hole walls are applied in list order, before any outline is
        drawn, so a hole only clears earlier filled walls). ``spec`` chooses origin and size
        (default: the world's bounds plus a two-cell margin at ``resolution``).
        """
        spec = spec or self.grid_spec(resolution, margin=2 * resolution)
        img = np.zeros(spec.shape, np.uint8)
        shift = 8
        scale = float(1 << shift)
        for wall in self.walls:
            px = np.round(spec.world_to_pixel(np.asarray(wall.points, float)) * scale).astype(np.int32)
            if wall.filled:
                cv2.fillPoly(img, [px], 1, lineType=cv2.LINE_8, shift=shift)
            elif wall.hole:
                cv2.fillPoly(img, [px], 0, lineType=cv2.LINE_8, shift=shift)
        for wall in self.walls:
            if wall.filled or wall.hole:
                continue
            px = np.round(spec.world_to_pixel(np.asarray(wall.points, float)) * scale).astype(np.int32)
            cv2.polylines(img, [px], bool(wall.closed), 1, thickness=1, lineType=cv2.LINE_8, shift=shift)
        for wall in self.walls:  # outlines of filled walls last, so that holes keep their rims
            if wall.filled or wall.hole:
                px = np.round(spec.world_to_pixel(np.asarray(wall.points, float)) * scale).astype(np.int32)
                cv2.polylines(img, [px], True, 1, thickness=1, lineType=cv2.LINE_8, shift=shift)
        return img.astype(bool), spec

    def known_raster(self, spec: GridSpec) -> np.ndarray:
        """Bool ``[row, col]`` on ``spec``: True where the ground truth is known, i.e. the cell's
        centre falls on a known cell of :attr:`known` (everywhere when ``known`` is None)."""
        if self.known is None:
            return np.ones(spec.shape, bool)
        mask, src = self.known
        y = spec.origin_y + (np.arange(spec.height) + 0.5) * spec.resolution    # cell centres, m
        x = spec.origin_x + (np.arange(spec.width) + 0.5) * spec.resolution
        rows = np.floor((y - src.origin_y) / src.resolution).astype(np.int64)
        cols = np.floor((x - src.origin_x) / src.resolution).astype(np.int64)
        in_r, in_c = (rows >= 0) & (rows < src.height), (cols >= 0) & (cols < src.width)
        out = np.zeros(spec.shape, bool)
        out[np.ix_(in_r, in_c)] = np.asarray(mask, bool)[np.ix_(rows[in_r], cols[in_c])]
        return out

    def free_raster(self, resolution: float = 0.05, spec: GridSpec | None = None,
                    clearance: float = 0.0, start: Pose2D | None = None) -> tuple[np.ndarray, GridSpec]:
        """Floor reachable from ``start`` (default: the ``start`` pose): ``(bool array, GridSpec)``.

        Flood fill over known (:meth:`known_raster`) non-wall cells from the start cell. With
        ``clearance`` > 0 (metres) only positions the robot's centre can reach are kept (walls and
        unknown cells dilated by ``clearance``).
        """
        start = start or self.start
        occ, spec = self.occupancy_raster(spec=spec, resolution=resolution)
        blocked = occ | ~self.known_raster(spec)
        if clearance > 0:
            dist = cv2.distanceTransform((~blocked).astype(np.uint8), cv2.DIST_L2, 5) * spec.resolution
            blocked = dist <= clearance
        r, c = spec.world_to_cell([start.x, start.y])
        if not spec.contains(np.array([r, c])) or blocked[r, c]:
            return np.zeros(spec.shape, bool), spec
        n, labels = cv2.connectedComponents((~blocked).astype(np.uint8), connectivity=4)
        return labels == labels[r, c], spec

    def reachable_floor(self, resolution: float = 0.05, spec: GridSpec | None = None,
                        radius: float = 0.267, start: Pose2D | None = None) -> tuple[np.ndarray, GridSpec]:
        """Floor a robot of ``radius`` metres starting at ``start`` can reach or see up close:
        ``(bool array, GridSpec)``.

        The cells its centre can reach (:meth:`free_raster` with ``clearance=radius``), grown by
        ``radius·√2`` plus a cell (the robot's footprint and the room corners beside it), within
        the start's floor. Unlike ``free_raster(clearance=0)`` it does not leak through an opening
        narrower than the robot (the gaps between the posts that bar the office's wing).
        """
        centre, spec = self.free_raster(resolution, spec, clearance=radius, start=start)
        floor, _ = self.free_raster(spec=spec, start=start)
        if not centre.any():
            return floor, spec
        dist = cv2.distanceTransform((~centre).astype(np.uint8), cv2.DIST_L2, 5) * spec.resolution
        return floor & (dist <= radius * math.sqrt(2.0) + spec.resolution), spec

    # ------------------------------------------------------------------ validation
    def validate(self, clearance: float = DEFAULT_CLEARANCE) -> World:
        """Check the world's consistency; raise :class:`WorldFileError` naming the field.

        Checks: bounds ordered and finite; every wall has ≥ 2 finite points inside the bounds and
        no zero-length piece; every named pose lies inside the bounds, outside filled walls (unless a later
        ``hole`` wall frees it again) and at least ``clearance`` metres from every wall; every
        route has ≥ 2 waypoints that satisfy the pose rules, and each straight leg between
        consecutive waypoints stays at least ``clearance`` metres from every wall piece.
        """
        src = self.source or f"world '{self.name}'"
        xmin, ymin, xmax, ymax = self.bounds
        if not (xmin < xmax and ymin < ymax):
            raise WorldFileError(f"{src}: bounds: need xmin < xmax and ymin < ymax, got {list(self.bounds)}")
        for i, wall in enumerate(self.walls):
            pts = np.asarray(wall.points, float)
            out = np.flatnonzero((pts[:, 0] < xmin) | (pts[:, 0] > xmax) | (pts[:, 1] < ymin) | (pts[:, 1] > ymax))
            if out.size:  # the ground-truth rasters cover the bounds only; lidar and physics would not
                raise WorldFileError(f"{src}: walls[{i}].points[{out[0]}]: {pts[out[0]].tolist()} is outside the "
                                     f"bounds {list(self.bounds)} (grow the bounds to hold every wall)")
            seg = wall.segments()
            length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
            bad = np.flatnonzero(length < 1e-6)
            if bad.size:
                raise WorldFileError(f"{src}: walls[{i}].points[{bad[0]}]: zero-length wall piece "
                                     f"(point repeated: {seg[bad[0], :2].tolist()})")
        segs = self.segments()

        def check_point(where: str, x: float, y: float) -> None:
            if not (xmin <= x <= xmax and ymin <= y <= ymax):
                raise WorldFileError(f"{where}: ({x:g}, {y:g}) is outside the bounds {list(self.bounds)}")
            if len(segs):
                d = point_segment_distance([[x, y]], segs[:, :2], segs[:, 2:])[0]
                j = int(np.argmin(d))
                if d[j] < clearance:
                    raise WorldFileError(f"{where}: ({x:g}, {y:g}) is inside a wall: {d[j]:.3f} m from "
                                         f"wall piece {segs[j].round(3).tolist()}, robot needs {clearance:.3f} m")
            inside = None  # index of the filled wall covering the point, holes in list order clear it
            for i, wall in enumerate(self.walls):
                if (wall.filled or wall.hole) and cv2.pointPolygonTest(
                        np.asarray(wall.points, np.float32), (x, y), False) > 0:
                    inside = i if wall.filled else None
            if inside is not None:
                raise WorldFileError(f"{where}: ({x:g}, {y:g}) is inside filled walls[{inside}]")

        for name, pose in self.poses.items():
            check_point(f"{src}: poses.{name}", pose.x, pose.y)
        for name, route in self.routes.items():
            where = f"{src}: routes.{name}"
            pts = np.asarray(route, float)
            if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.all(np.isfinite(pts)):
                raise WorldFileError(f"{where}: expected at least two finite [x, y] waypoints, got shape "
                                     f"{pts.shape}")
            for k, (x, y) in enumerate(pts):
                check_point(f"{where}[{k}]", float(x), float(y))
            if len(segs):  # legs: every wall piece at least `clearance` from every leg
                d = segment_segment_distance(pts[:-1], pts[1:], segs[:, :2], segs[:, 2:])
                k, j = np.unravel_index(int(np.argmin(d)), d.shape)
                if d[k, j] < clearance:
                    a, b = pts[k].round(4).tolist(), pts[k + 1].round(4).tolist()
                    raise WorldFileError(f"{where}[{k + 1}]: the leg from [{k}] {a} to [{k + 1}] {b} passes "
                                         f"{d[k, j]:.3f} m from wall piece {segs[j].round(3).tolist()}, "
                                         f"robot needs {clearance:.3f} m")
        return self

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """The world as a plain dictionary in the file format (headings in degrees)."""
        walls = []
        for w in self.walls:
            d: dict[str, Any] = {"points": [[round(float(x), 4), round(float(y), 4)] for x, y in w.points]}
            if tuple(w.color) != DEFAULT_WALL_COLOR:
                d["color"] = [int(c) for c in w.color]
            if w.closed:
                d["closed"] = True
            if w.filled:
                d["filled"] = True
            if w.hole:
                d["hole"] = True
            walls.append(d)
        return {
            "name": self.name,
            "description": self.description,
            "bounds": [float(b) for b in self.bounds],
            "poses": {k: [round(p.x, 4), round(p.y, 4), round(math.degrees(p.theta), 3)]
                      for k, p in self.poses.items()},
            "walls": walls,
            **({"routes": {k: [[round(float(x), 4), round(float(y), 4)] for x, y in np.asarray(r, float)]
                           for k, r in self.routes.items()}} if self.routes else {}),
        }

    def to_text(self, suffix: str = ".yaml") -> str:
        """The world file's text: YAML for ``suffix`` ``.yaml``/``.yml``, JSON for any other."""
        d = self.to_dict()
        if suffix in (".yaml", ".yml"):
            import yaml
            return yaml.safe_dump(d, sort_keys=False, default_flow_style=None, width=120)
        return to_json(d, indent=1)

    def save(self, path: str | Path) -> Path:
        """Write the world as YAML (``.yaml``/``.yml``) or JSON (any other suffix); returns ``path``.

        Written atomically; :func:`pslam.sim.world.writer.write_world` also adds a comment header.
        """
        from pslam.io.atomic import write_text_atomic

        return write_text_atomic(path, self.to_text(Path(path).suffix))


# ---------------------------------------------------------------------- parsing
def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise WorldFileError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise WorldFileError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _numbers(value, n: int | tuple[int, ...], where: str) -> list[float]:
    ns = (n,) if isinstance(n, int) else n
    if not isinstance(value, (list, tuple)) or len(value) not in ns:
        want = " or ".join(str(k) for k in ns)
        raise WorldFileError(f"{where}: expected a list of {want} numbers, got {value!r}")
    return [_number(v, f"{where}[{i}]") for i, v in enumerate(value)]


def world_from_dict(d: Any, source: str = "<dict>", clearance: float = DEFAULT_CLEARANCE) -> World:
    """Parse and validate a world dictionary (the file format above); ``source`` names it in errors."""
    if not isinstance(d, dict):
        raise WorldFileError(f"{source}: the top level must be a mapping with name, bounds, walls, poses")
    known = {"name", "description", "bounds", "walls", "poses", "routes"}
    unknown = sorted(set(d) - known)
    if unknown:
        raise WorldFileError(f"{source}: {unknown[0]}: unknown field (expected one of {sorted(known)})")
    for key in ("name", "bounds", "walls"):
        if key not in d:
            raise WorldFileError(f"{source}: {key}: required field is missing")
    if not isinstance(d["name"], str) or not d["name"]:
        raise WorldFileError(f"{source}: name: expected a non-empty string, got {d['name']!r}")
    bounds = tuple(_numbers(d["bounds"], 4, f"{source}: bounds"))
    if not isinstance(d["walls"], list):
        raise WorldFileError(f"{source}: walls: expected a list of walls, got {type(d['walls']).__name__}")
    walls = []
    for i, wd in enumerate(d["walls"]):
        where = f"{source}: walls[{i}]"
        if not isinstance(wd, dict) or "points" not in wd:
            raise WorldFileError(f"{where}: expected a mapping with 'points', got {wd!r}")
        extra = sorted(set(wd) - {"points", "color", "closed", "filled", "hole"})
        if extra:
            raise WorldFileError(f"{where}.{extra[0]}: unknown field (expected points, color, closed, filled, hole)")
        pts = wd["points"]
        if not isinstance(pts, list) or len(pts) < 2:
            raise WorldFileError(f"{where}.points: expected a list of at least two [x, y] points, got {pts!r}")
        points = np.array([_numbers(p, 2, f"{where}.points[{j}]") for j, p in enumerate(pts)], float)
        color = DEFAULT_WALL_COLOR
        if "color" in wd:
            c = _numbers(wd["color"], 3, f"{where}.color")
            if any(v < 0 or v > 255 for v in c):
                raise WorldFileError(f"{where}.color: RGB values must be within 0..255, got {wd['color']!r}")
            color = tuple(int(round(v)) for v in c)
        flags = {}
        for flag in ("closed", "filled", "hole"):
            v = wd.get(flag, False)
            if not isinstance(v, bool):
                raise WorldFileError(f"{where}.{flag}: expected true or false, got {v!r}")
            flags[flag] = v
        if flags["filled"] and flags["hole"]:
            raise WorldFileError(f"{where}.hole: a wall cannot be both filled and a hole")
        for flag in ("filled", "hole"):
            if flags[flag] and len(points) < 3:
                raise WorldFileError(f"{where}.points: a {flag} wall needs at least three points")
        walls.append(Wall(points, color, **flags))
    poses = {}
    pd = d.get("poses", {}) or {}
    if not isinstance(pd, dict):
        raise WorldFileError(f"{source}: poses: expected a mapping of name: [x, y, heading_deg]")
    for name, p in pd.items():
        x, y, *h = _numbers(p, (2, 3), f"{source}: poses.{name}")
        poses[str(name)] = Pose2D(x, y, math.radians(h[0]) if h else 0.0)
    routes = {}
    rd = d.get("routes", {}) or {}
    if not isinstance(rd, dict):
        raise WorldFileError(f"{source}: routes: expected a mapping of name: [[x, y], [x, y], ...]")
    for name, r in rd.items():
        where = f"{source}: routes.{name}"
        if not isinstance(r, list) or len(r) < 2:
            raise WorldFileError(f"{where}: expected a list of at least two [x, y] waypoints, got {r!r}")
        routes[str(name)] = np.array([_numbers(p, 2, f"{where}[{k}]") for k, p in enumerate(r)], float)
    if not isinstance(d.get("description", "") or "", str):
        raise WorldFileError(f"{source}: description: expected text, got {d['description']!r}")
    world = World(name=d["name"], bounds=bounds, walls=walls, poses=poses,
                  description=d.get("description", "") or "", source=source, routes=routes)
    return world.validate(clearance)
