"""Procedural office worlds and the builders of the built-in worlds.

All lengths are metres, in the world frame (x east, y north); poses are :class:`Pose2D`.

Geometry model. A building is a set of axis-aligned rectangular *spaces* (rooms, corridors,
recesses) laid out on wall *centre lines*. Walls have a thickness (``wall_thickness``, default
5 cm) and are modelled by their *faces*: every space is outlined by a polyline inset by half the
thickness, coloured with that space's colour, so a lidar beam sees the colour of the room it is
in (texture mapping) and a partition between two rooms is two parallel segments. A door is an
opening in a shared centre line: both faces are broken there and closed by half-jambs, so the
clear opening is exactly the door width. The outside of the building is one more outline (the
exterior face of the outer walls). Keep rasters at a resolution ≥ ``wall_thickness`` so that the
two faces of a wall fall in the same or adjacent cells (no free slivers inside walls).

Public API:

* :class:`OfficeParams`, :func:`generate_office` (a :class:`World`) and
  :func:`generate_office_layout` (the world plus the rooms' rectangles, for tests and analysis);
* :func:`office_layout` / :func:`office_world`, :func:`l_corridor_layout` / :func:`l_corridor_world`,
  the builders of ``worlds/office.yaml`` and ``worlds/l_corridor.yaml``;
* :func:`tour_route`: a closed route from ``start`` through every reachable room of a layout
  (the ``tour`` route of ``office`` and of generated offices);
* ``python -m pslam.sim.world.generator --write-builtin`` regenerates the built-in files,
  ``python -m pslam.sim.world.generator --seed N --out file.yaml`` writes a random office.
"""
from __future__ import annotations

import argparse
import colorsys
import math
import textwrap
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from pslam.core.geometry import Pose2D, point_segment_distance
from pslam.sim.world.loading import WORLDS_DIR
from pslam.sim.world.world import Wall, World, segment_segment_distance

CORRIDOR_COLOR = (128, 128, 128)
EXTERIOR_COLOR = (90, 90, 90)
DOOR_COLOR = (139, 94, 60)
_EPS = 1e-7
_ND = 6  # coordinates are rounded to micrometres, so that layouts are exact and reproducible

Rect = tuple[float, float, float, float]


# ====================================================================== layout records
@dataclass(frozen=True)
class Space:
    """One rectangular space of a layout.

    Attributes:
        name: e.g. ``S3`` (south row, module 3), ``N1``, ``BW0`` (branch, west side), ``corridor``.
        rect: ``(xmin, ymin, xmax, ymax)`` of its wall centre lines, metres, world frame.
        color: RGB of its wall faces.
        kind: ``room`` (a plain module), ``double`` (two modules merged), ``closet`` (room with a
            closed cupboard in a back corner), ``partition`` (room with a partial inner wall),
            ``narrow`` (the odd room opposite a corridor junction), ``corridor`` or ``recess``.
        doors: its openings as ``(x1, y1, x2, y2)`` centre-line segments.
        reachable: whether the layout intends it to be reachable from ``start``.
        mirrored: the door is at the other end than in the row's module.
    """

    name: str
    rect: Rect
    color: tuple[int, int, int]
    kind: str
    doors: tuple[tuple[float, float, float, float], ...] = ()
    reachable: bool = True
    mirrored: bool = False

    @property
    def centre(self) -> tuple[float, float]:
        """Centre of the rectangle (metres, world frame)."""
        x0, y0, x1, y1 = self.rect
        return (0.5 * (x0 + x1), 0.5 * (y0 + y1))

    @property
    def is_room(self) -> bool:
        return self.kind not in ("corridor", "recess")


@dataclass
class OfficeLayout:
    """A generated world together with the spaces it was built from."""

    world: World
    spaces: list[Space]

    @property
    def rooms(self) -> list[Space]:
        """The rooms (spaces other than corridors and recesses)."""
        return [s for s in self.spaces if s.is_room]

    def reachability(self, resolution: float = 0.05, clearance: float = 0.27) -> dict[str, bool]:
        """Whether each space's centre cell is reachable from ``start`` by the robot's centre
        (``free_raster`` with ``clearance`` metres)."""
        free, spec = self.world.free_raster(resolution=resolution, clearance=clearance)
        out = {}
        for s in self.spaces:
            r, c = spec.world_to_cell(np.array(s.centre))
            out[s.name] = bool(spec.contains(np.array([r, c])) and free[r, c])
        return out

    def unreachable_rooms(self, resolution: float = 0.05, clearance: float = 0.27) -> list[str]:
        """Names of rooms meant to be reachable whose centre is not reachable (should be empty)."""
        reach = self.reachability(resolution, clearance)
        return [s.name for s in self.rooms if s.reachable and not reach[s.name]]


# ====================================================================== geometry engine
def _r(v: float) -> float:
    return round(float(v), _ND) + 0.0


def _simplify(points: list[tuple[float, float]], closed: bool) -> list[tuple[float, float]]:
    """Drop repeated points and middle points of straight runs."""
    pts: list[tuple[float, float]] = []
    for p in points:
        p = (_r(p[0]), _r(p[1]))
        if not pts or abs(p[0] - pts[-1][0]) > _EPS or abs(p[1] - pts[-1][1]) > _EPS:
            pts.append(p)
    if closed and len(pts) > 1 and abs(pts[0][0] - pts[-1][0]) < _EPS and abs(pts[0][1] - pts[-1][1]) < _EPS:
        pts.pop()

    def straight(a, b, c) -> bool:
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        dot = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1])
        return abs(cross) < 1e-9 and dot > 0

    changed = True
    while changed and len(pts) > 2:
        changed = False
        n = len(pts)
        rng = range(n) if closed else range(1, n - 1)
        for i in rng:
            a, b, c = pts[i - 1], pts[i], pts[(i + 1) % n]
            if straight(a, b, c):
                del pts[i]
                changed = True
                break
    return pts


def _space_faces(rect: Rect, openings: list[tuple[str, float, float, float]], h: float) -> list[tuple[list, bool]]:
    """The inner face of a space as polylines ``(points, closed)``, broken at its openings.

    ``openings`` are ``(axis, coord, a, b)``: axis ``'h'`` is the line ``y = coord`` between
    ``x = a`` and ``x = b``; ``'v'`` the line ``x = coord`` between ``y = a`` and ``y = b``.
    """
    x0, y0, x1, y1 = rect
    X0, Y0, X1, Y1 = x0 + h, y0 + h, x1 - h, y1 - h
    # sides counter-clockwise: start corner, end corner, axis, centre-line coord, along-range
    sides = [((X0, Y0), (X1, Y0), "h", y0), ((X1, Y0), (X1, Y1), "v", x1),
             ((X1, Y1), (X0, Y1), "h", y1), ((X0, Y1), (X0, Y0), "v", x0)]
    seq: list = []
    for p, q, axis, c in sides:
        seq.append(p)
        k = 0 if axis == "h" else 1  # index of the along-coordinate
        lo, hi = sorted((p[k], q[k]))
        forward = q[k] > p[k]
        ops = []
        for ax, cc, a, b in openings:
            if ax != axis or abs(cc - c) > _EPS:
                continue
            a, b = sorted((a, b))
            if b <= lo + _EPS or a >= hi - _EPS:
                continue  # on the same line, but another space's part of it
            if a < lo - _EPS or b > hi + _EPS:
                raise ValueError(f"opening {axis}@{c:g} [{a:g}, {b:g}] does not fit the side [{lo:g}, {hi:g}] "
                                 f"of space {rect}")
            ops.append((a, b))
        ops.sort(reverse=not forward)
        for a, b in ops:
            e1, e2 = (a, b) if forward else (b, a)
            face = p[1 - k]

            def pt(along, across):
                return (along, across) if k == 0 else (across, along)
            seq += [pt(e1, face), pt(e1, c), None, pt(e2, c), pt(e2, face)]
    if None not in seq:
        return [(_simplify(seq, True), True)]
    i = seq.index(None)
    seq = seq[i + 1:] + seq[:i] + [None]
    out, cur = [], []
    for p in seq:
        if p is None:
            if len(cur) >= 2:
                out.append((_simplify(cur, False), False))
            cur = []
        else:
            cur.append(p)
    return out


def _union_outline(rects: list[Rect]) -> list[list[tuple[float, float]]]:
    """Closed boundary loops of a union of axis-aligned rectangles (counter-clockwise outside)."""
    xs = sorted({_r(v) for r in rects for v in (r[0], r[2])})
    ys = sorted({_r(v) for r in rects for v in (r[1], r[3])})
    ix = {v: i for i, v in enumerate(xs)}
    iy = {v: i for i, v in enumerate(ys)}
    nx, ny = len(xs) - 1, len(ys) - 1
    cov = np.zeros((nx, ny), bool)
    for r in rects:
        cov[ix[_r(r[0])]:ix[_r(r[2])], iy[_r(r[1])]:iy[_r(r[3])]] = True

    def c(i, j):
        return 0 <= i < nx and 0 <= j < ny and cov[i, j]
    nxt: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for i in range(nx):
        for j in range(ny):
            if not cov[i, j]:
                continue
            if not c(i, j - 1):
                nxt.setdefault((i, j), []).append((i + 1, j))
            if not c(i + 1, j):
                nxt.setdefault((i + 1, j), []).append((i + 1, j + 1))
            if not c(i, j + 1):
                nxt.setdefault((i + 1, j + 1), []).append((i, j + 1))
            if not c(i - 1, j):
                nxt.setdefault((i, j + 1), []).append((i, j))
    loops = []
    while nxt:
        start = min(nxt)
        loop, cur = [start], start
        while True:
            ends = nxt[cur]
            e = ends.pop(0)
            if not ends:
                del nxt[cur]
            cur = e
            if cur == start:
                break
            loop.append(cur)
        loops.append(_simplify([(xs[i], ys[j]) for i, j in loop], True))
    return loops


class _Plan:
    """Accumulates spaces, openings and extra walls; :meth:`build` turns them into walls."""

    def __init__(self, wall_thickness: float):
        self.h = wall_thickness / 2.0
        self.spaces: list[dict] = []
        self.openings: list[tuple[str, float, float, float]] = []
        self.extra: list[Wall] = []

    def space(self, name: str, rect: Rect, color, kind: str, reachable: bool = True, mirrored: bool = False):
        x0, y0, x1, y1 = (_r(v) for v in rect)
        rect = (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))
        self.spaces.append(dict(name=name, rect=rect, color=tuple(int(v) for v in color), kind=kind,
                                reachable=reachable, mirrored=mirrored))

    def opening(self, p, q) -> None:
        """An opening (door, full-width junction) along an axis-aligned centre-line segment p–q."""
        (px, py), (qx, qy) = (_r(p[0]), _r(p[1])), (_r(q[0]), _r(q[1]))
        if abs(py - qy) < _EPS:
            self.openings.append(("h", py, px, qx))
        elif abs(px - qx) < _EPS:
            self.openings.append(("v", px, py, qy))
        else:
            raise ValueError(f"openings must be axis-aligned, got {p} - {q}")

    def wall(self, points, color, closed: bool = False) -> None:
        self.extra.append(Wall(np.array(_simplify([tuple(p) for p in points], closed), float),
                               tuple(int(v) for v in color), closed=closed))

    def build(self, exterior_color=EXTERIOR_COLOR) -> tuple[list[Wall], list[Space], Rect]:
        walls: list[Wall] = []
        spaces: list[Space] = []
        used = [0] * len(self.openings)
        for s in self.spaces:
            for polyline, closed in _space_faces(s["rect"], self.openings, self.h):
                walls.append(Wall(np.array(polyline, float), s["color"], closed=closed))
            doors = []
            x0, y0, x1, y1 = s["rect"]
            for k, (ax, c, a, b) in enumerate(self.openings):
                lo, hi = sorted((a, b))
                on = ((ax == "h" and (abs(c - y0) < _EPS or abs(c - y1) < _EPS) and lo < x1 - _EPS and hi > x0 + _EPS)
                      or (ax == "v" and (abs(c - x0) < _EPS or abs(c - x1) < _EPS) and lo < y1 - _EPS and hi > y0 + _EPS))
                if on:
                    used[k] += 1
                    doors.append((lo, c, hi, c) if ax == "h" else (c, lo, c, hi))
            spaces.append(Space(s["name"], s["rect"], s["color"], s["kind"], tuple(doors),
                                s["reachable"], s["mirrored"]))
        for k, n in enumerate(used):
            if n < 2:
                raise ValueError(f"opening {self.openings[k]} joins {n} space(s), expected 2")
        walls += self.extra
        h = self.h
        grown = [(x0 - h, y0 - h, x1 + h, y1 + h) for x0, y0, x1, y1 in (s.rect for s in spaces)]
        for loop in _union_outline(grown):
            walls.append(Wall(np.array(loop, float), tuple(exterior_color), closed=True))
        extent = (min(r[0] for r in grown), min(r[1] for r in grown), max(r[2] for r in grown), max(r[3] for r in grown))
        return walls, spaces, extent


# ====================================================================== rows of rooms
#: maps room-local (u along the corridor, v from the corridor wall to the back wall) to world
Frame = Callable[[float, float], tuple[float, float]]


def _frame_south(y_wall: float) -> Frame:
    return lambda u, v: (u, y_wall - v)


def _frame_north(y_wall: float) -> Frame:
    return lambda u, v: (u, y_wall + v)


def _frame_west(x_wall: float) -> Frame:
    return lambda u, v: (x_wall - v, u)


def _frame_east(x_wall: float) -> Frame:
    return lambda u, v: (x_wall + v, u)


def _add_room(plan: _Plan, name: str, frame: Frame, u0: float, width: float, depth: float, color,
              kind: str, door_low: bool, door_width: float, door_offset: float,
              reachable: bool = True, mirrored: bool = False) -> None:
    """A room on a corridor: local u ∈ [u0, u0 + width] along the wall, v ∈ [0, depth] into the room.

    The door (clear width ``door_width``) starts ``door_offset`` from the inner face of the room's
    low-u side wall (``door_low``) or high-u side wall; ``narrow`` rooms get a centred door.
    """
    h = plan.h
    u1 = u0 + width
    (ax, ay), (bx, by) = frame(u0, 0.0), frame(u1, depth)
    plan.space(name, (ax, ay, bx, by), color, kind, reachable, mirrored)
    if kind == "narrow":
        da = u0 + 0.5 * (width - door_width)
    elif door_low:
        da = u0 + h + door_offset
    else:
        da = u1 - h - door_offset - door_width
    plan.opening(frame(da, 0.0), frame(da + door_width, 0.0))
    # furniture-like structure on the side away from the door
    far_low = not door_low
    if kind == "closet":
        cw_, cd = max(0.6, 0.35 * width), max(0.6, 0.3 * depth)
        us = u0 + h if far_low else u1 - h
        ui = us + cw_ if far_low else us - cw_
        vb = depth - h
        plan.wall([frame(us, vb - cd), frame(ui, vb - cd), frame(ui, vb)], color)
    elif kind == "partition":
        up = u0 + width / 3.0 if far_low else u1 - width / 3.0
        vb, length = depth - h, 0.45 * depth
        plan.wall([frame(up - h, vb), frame(up - h, vb - length), frame(up + h, vb - length), frame(up + h, vb)], color)


def _palette(n: int, hue0: float) -> list[tuple[int, int, int]]:
    """``n`` distinct, clearly non-grey RGB colours (golden-ratio hue steps from ``hue0``)."""
    out: list[tuple[int, int, int]] = []
    k = 0
    while len(out) < n:
        hue = (hue0 + 0.618033988749895 * k) % 1.0
        sat = 0.45 + 0.35 * ((0.381966 * k + 0.2) % 1.0)
        val = 0.65 + 0.3 * ((0.7548776662 * k + 0.5) % 1.0)
        rgb = tuple(int(round(255 * v)) for v in colorsys.hsv_to_rgb(hue, sat, val))
        if rgb not in out:
            out.append(rgb)
        k += 1
    return out


# ====================================================================== scripted routes
#: Clearance (m) every leg of a generated route keeps from every wall: the robot's collision
#: distance (0.267 m radius + 0.02 m wall radius in the physics) plus room for tracking error.
#: Door legs run through the middle of the 0.9 m opening (0.45 m from the jambs).
ROUTE_CLEARANCE = 0.4
#: How far past the door line (m) the route's point "just inside the door" lies.
ROUTE_DOOR_STEP = 0.7
#: Clearances (m) tried, in order, for a room's visiting point (nearest to the room centre wins).
ROUTE_ROOM_CLEARANCES = (0.7, 0.55, 0.45)


def _door_centre(door) -> np.ndarray:
    x1, y1, x2, y2 = door
    return np.array([0.5 * (x1 + x2), 0.5 * (y1 + y2)])


def _corridor_axis(rect: Rect) -> int:
    """0 when a corridor runs along x (its centre line is y = const), 1 when along y."""
    x0, y0, x1, y1 = rect
    return 0 if (x1 - x0) >= (y1 - y0) else 1


def _on_centre_line(rect: Rect, p) -> np.ndarray:
    """``p`` moved across the corridor ``rect`` onto its centre line."""
    k = _corridor_axis(rect)
    q = np.array(p, float)
    q[1 - k] = 0.5 * (rect[1 - k] + rect[3 - k])
    return q


def _clear(segs: np.ndarray, a, b, clearance: float) -> bool:
    """Whether the leg a–b keeps ``clearance`` from every wall piece."""
    if not len(segs):
        return True
    d = segment_segment_distance(np.reshape(a, (1, 2)), np.reshape(b, (1, 2)), segs[:, :2], segs[:, 2:])
    return bool(d.min() >= clearance)


def _room_visit(room: Space, door, segs: np.ndarray, step: float = 0.1) -> list[np.ndarray]:
    """Waypoints of a visit through ``door``: [in front of the door, just inside, room point].

    The room point is the point of a ``step`` grid in the room nearest its centre that keeps
    :data:`ROUTE_ROOM_CLEARANCES` from every wall (partitions, closets) and whose leg from the
    point just inside the door keeps :data:`ROUTE_CLEARANCE`.
    """
    m = _door_centre(door)
    x0, y0, x1, y1 = room.rect
    normal = np.array([0.0, 1.0]) if abs(door[1] - door[3]) < _EPS else np.array([1.0, 0.0])
    if np.dot(np.array(room.centre) - m, normal) < 0:
        normal = -normal
    inside = m + ROUTE_DOOR_STEP * normal
    pts = [inside]
    centre = np.array(room.centre)
    for c in ROUTE_ROOM_CLEARANCES:
        xs = np.arange(x0 + c, x1 - c + 1e-9, step)
        ys = np.arange(y0 + c, y1 - c + 1e-9, step)
        if not len(xs) or not len(ys):
            continue
        cand = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
        ok = point_segment_distance(cand, segs[:, :2], segs[:, 2:]).min(axis=1) >= c
        cand = cand[ok]
        cand = cand[np.argsort(np.linalg.norm(cand - centre, axis=1), kind="stable")]
        best = next((q for q in cand if _clear(segs, inside, q, ROUTE_CLEARANCE)), None)
        if best is not None:
            pts.append(best)
            break
    return pts


def tour_route(layout: OfficeLayout, start=None) -> np.ndarray:
    """A closed route ``(W, 2)`` from ``start`` (default: the world's) through every reachable room.

    It follows the centre line of the start's corridor in increasing along-corridor order of
    the doors; at each reachable room it drives to the centre line in front of the door, through
    the door's middle to a point just inside, on to a point in the room clear of partitions and
    closets (:func:`_room_visit`), and back out the same way; at an opening into another reachable
    corridor (an L or T branch) it tours that corridor the same way, away from the junction, and
    returns to the junction. Finally it drives back to ``start``, closing the loop.
    """
    world = layout.world
    segs = world.segments()
    start = np.array([world.start.x, world.start.y] if start is None else start, float)
    spaces = [s for s in layout.spaces if s.reachable]
    corridors = [s for s in spaces if s.kind == "corridor"]

    def holder(p):
        for s in corridors:
            x0, y0, x1, y1 = s.rect
            if x0 < p[0] < x1 and y0 < p[1] < y1:
                return s
        raise ValueError(f"layout {world.name!r}: start {p.tolist()} is in no reachable corridor")

    def other(space: Space, door):
        return next((s for s in spaces if s is not space and door in s.doors), None)

    visited: set[str] = set()

    def tour(corr: Space, entry: np.ndarray, from_end: bool) -> list[np.ndarray]:
        """Waypoints touring ``corr`` entered at ``entry``: its doors in increasing along-corridor
        coordinate (``from_end``: the start's corridor) or distance from ``entry`` (a branch)."""
        visited.add(corr.name)
        k = _corridor_axis(corr.rect)
        stops = []  # (order key, is a corridor, waypoints)
        for door in corr.doors:
            nb = other(corr, door)
            if nb is None or nb.name in visited:
                continue
            front = _on_centre_line(corr.rect, _door_centre(door))
            if nb.kind == "corridor":
                sub = [front] + tour(nb, front, False) + [front]
            elif nb.is_room:
                visit = _room_visit(nb, door, segs)
                sub = [front] + visit + visit[-2::-1] + [front]
            else:
                continue
            key = float(front[k]) if from_end else abs(float(front[k] - entry[k]))
            stops.append((key, nb.kind == "corridor", sub))
        stops.sort(key=lambda t: (t[0], t[1]))
        return [p for _, _, sub in stops for p in sub]

    pts = [start] + tour(holder(start), start, True) + [start]
    out = [pts[0]]
    for p in pts[1:]:  # drop repeated points (two doors facing each other share the front point)
        if np.linalg.norm(p - out[-1]) > 1e-6:
            out.append(p)
    return np.round(np.array(out, float), 4) + 0.0


def _route_world_check(world: World, clearance: float = ROUTE_CLEARANCE) -> None:
    """Validate ``world``'s routes with the generator's larger ``clearance`` (legs keep room for
    tracking error), then with the loader's default."""
    World(world.name, world.bounds, world.walls, {}, source=f"routes of world '{world.name}'",
          routes=world.routes).validate(clearance)
    world.validate()


# ====================================================================== random offices
_RANGE_FIELDS = ("rooms_per_side", "room_width", "room_depth", "branch_rooms")

@dataclass
class OfficeParams:
    """Parameters of :func:`generate_office` (lengths in metres; ranges are inclusive ``(lo, hi)``).

    The building is a main corridor running east (x) with a row of rooms on each side, and
    optionally a second corridor branching north (an ``L`` at the east end or a ``T`` in the
    middle) with rooms on both of its sides. Each row repeats one *module* (room width × depth,
    door position); some rooms are mirrored (door at the other end) and a few are irregular.
    """

    #: number of room modules per side of the main corridor
    rooms_per_side: tuple[int, int] = (4, 7)
    #: module width along the corridor (drawn once per building, shared by all rows)
    room_width: tuple[float, float] = (3.0, 4.5)
    #: module depth away from the corridor (drawn per side of the main corridor)
    room_depth: tuple[float, float] = (3.5, 6.0)
    #: clear corridor width (between wall centre lines)
    corridor_width: float = 2.0
    #: clear door opening; at least 0.8 m so that the 0.53 m wide robot passes
    door_width: float = 0.9
    #: distance from a room's side wall (inner face) to its door's near edge
    door_offset: float = 0.4
    #: wall thickness (distance between a wall's two faces); keep ≤ the raster resolution used
    wall_thickness: float = 0.05
    #: probability that a room is mirrored (door at the other end than in its row's module)
    p_mirror: float = 0.3
    #: probability that a module slot is irregular (merged double room, closet or inner partition)
    p_irregular: float = 0.15
    #: probability of a second corridor
    p_branch: float = 0.5
    #: shape of the second corridor: "L" (at the east end), "T" (in the middle) or "any"
    branch_kind: str = "any"
    #: room modules per side of the second corridor
    branch_rooms: tuple[int, int] = (2, 4)
    #: RGB of corridor wall faces
    corridor_color: tuple[int, int, int] = CORRIDOR_COLOR
    #: RGB of the building's exterior face
    exterior_color: tuple[int, int, int] = EXTERIOR_COLOR
    #: free space around the building inside the world's bounds
    margin: float = 1.0
    #: room sizes are rounded to multiples of this
    quantum: float = 0.05

    def __post_init__(self):
        for f in fields(self):  # YAML/JSON configs give lists: store tuples
            v = getattr(self, f.name)
            if isinstance(v, list):
                setattr(self, f.name, tuple(v))
            elif f.name in _RANGE_FIELDS and isinstance(v, (int, float)) and not isinstance(v, bool):
                setattr(self, f.name, (v, v))  # a single value fixes the range
        self.validate()

    def validate(self) -> OfficeParams:
        """Raise ``ValueError`` naming the offending field."""
        def fail(name, msg):
            raise ValueError(f"OfficeParams.{name}: {msg}, got {getattr(self, name)!r}")

        def rng2(name, lo_min, integer=False):
            v = getattr(self, name)
            if not (isinstance(v, tuple) and len(v) == 2):
                fail(name, "expected a (lo, hi) pair")
            if any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in v):
                fail(name, "expected finite numbers")
            if integer and any(int(x) != x for x in v):
                fail(name, "expected integers")
            if not (lo_min <= v[0] <= v[1]):
                fail(name, f"need {lo_min} <= lo <= hi")

        def num(name, lo, hi=math.inf):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v <= hi):
                fail(name, f"expected a number in [{lo}, {hi}]")

        def rgb(name):
            v = getattr(self, name)
            if not (isinstance(v, tuple) and len(v) == 3 and all(isinstance(c, int) and 0 <= c <= 255 for c in v)):
                fail(name, "expected three integers 0..255")

        num("wall_thickness", 0.005, 0.3)
        num("door_width", 0.8, 5.0)
        num("door_offset", 0.0, 10.0)
        num("corridor_width", max(1.2, self.door_width + self.wall_thickness + 0.1), 10.0)
        rng2("rooms_per_side", 1, integer=True)
        rng2("room_width", self.door_width + 2 * self.door_offset + self.wall_thickness + 0.1)
        if self.room_width[0] < 2.0:
            fail("room_width", "rooms must be at least 2 m wide")
        rng2("room_depth", 2.0)
        rng2("branch_rooms", 1, integer=True)
        for p in ("p_mirror", "p_irregular", "p_branch"):
            num(p, 0.0, 1.0)
        if self.branch_kind not in ("L", "T", "any"):
            fail("branch_kind", "expected 'L', 'T' or 'any'")
        rgb("corridor_color")
        rgb("exterior_color")
        num("margin", 0.0, 100.0)
        num("quantum", 0.001, 1.0)
        return self


def _rng(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise TypeError(f"rng: expected a numpy Generator or an int seed, got {type(rng).__name__}")


def generate_office_layout(rng: np.random.Generator | int, *, params: OfficeParams | None = None) -> OfficeLayout:
    """A random office (see :class:`OfficeParams`) with its spaces; all draws come from ``rng``."""
    seed = int(rng) if isinstance(rng, (int, np.integer)) else None
    rng = _rng(rng)
    p = params or OfficeParams()
    q = p.quantum

    def quant(v):
        return _r(round(v / q) * q)

    n = int(rng.integers(p.rooms_per_side[0], p.rooms_per_side[1] + 1))
    w = quant(rng.uniform(*p.room_width))
    ds, dn = quant(rng.uniform(*p.room_depth)), quant(rng.uniform(*p.room_depth))
    cw = float(p.corridor_width)
    has_branch = bool(rng.random() < p.p_branch)
    kind = p.branch_kind if p.branch_kind != "any" else ("L" if rng.random() < 0.5 else "T")
    if kind == "T" and n < 2:
        kind = "L"
    k = (n if kind == "L" else int(rng.integers(1, n))) if has_branch else None
    m = int(rng.integers(p.branch_rooms[0], p.branch_rooms[1] + 1)) if has_branch else 0
    hue0 = float(rng.random())

    y_s, y_n = ds, ds + cw  # the main corridor's wall centre lines
    length = n * w + (cw if has_branch else 0.0)
    xk = k * w if has_branch else None

    # slots along the main corridor: (u0, width, kind) for each row
    def row_slots(north: bool):
        slots = []
        for j in range(n):
            u0 = j * w + (cw if has_branch and j >= k else 0.0)
            slots.append([u0, w, "room"])
        if has_branch and not north:
            slots.insert(k, [xk, cw, "narrow"])
        return slots

    rows = [("S", _frame_south(y_s), ds, row_slots(False)), ("N", _frame_north(y_n), dn, row_slots(True))]
    if has_branch:
        yb = y_n + dn  # branch rooms start above the north row
        rows += [("BW", _frame_west(xk), dn, [[yb + j * w, w, "room"] for j in range(m)]),
                 ("BE", _frame_east(xk + cw), dn, [[yb + j * w, w, "room"] for j in range(m)])]

    rooms = []  # (name, frame, u0, width, depth, kind, door_low, mirrored)
    for row, frame, depth, slots in rows:
        module_door_low = bool(rng.random() < 0.5)
        j = 0
        while j < len(slots):
            u0, width, sk = slots[j]
            name = f"{row}{j}"
            span = 1
            if sk == "room" and rng.random() < p.p_irregular:
                choice = int(rng.integers(3))
                nxt = slots[j + 1] if j + 1 < len(slots) else None
                if choice == 0 and nxt is not None and nxt[2] == "room" and abs(nxt[0] - (u0 + width)) < _EPS:
                    sk, width, span = "double", width + nxt[1], 2
                    name = f"{row}{j}-{j + 1}"
                else:
                    sk = "closet" if choice == 1 else "partition"
            mirrored = bool(rng.random() < p.p_mirror)
            rooms.append((name, frame, u0, width, depth, sk, module_door_low != mirrored, mirrored))
            j += span

    colors = _palette(len(rooms), hue0)
    plan = _Plan(p.wall_thickness)
    plan.space("corridor", (0.0, y_s, length, y_n), p.corridor_color, "corridor")
    if has_branch:
        plan.space("branch", (xk, y_n, xk + cw, y_n + dn + m * w), p.corridor_color, "corridor")
        plan.opening((xk + plan.h, y_n), (xk + cw - plan.h, y_n))
    for (name, frame, u0, width, depth, sk, door_low, mirrored), color in zip(rooms, colors):
        _add_room(plan, name, frame, u0, width, depth, color, sk, door_low, p.door_width, p.door_offset,
                  mirrored=mirrored)
    walls, spaces, ext = plan.build(p.exterior_color)
    start = Pose2D(min(1.0, 0.25 * n * w), 0.5 * (y_s + y_n), 0.0)
    mg = p.margin
    name = f"office_seed{seed}" if seed is not None else "office_random"
    desc = (f"procedural office: {n} modules of {w:g} x {ds:g}/{dn:g} m per side of a {cw:g} m corridor"
            + (f", {kind}-branch with {m} rooms per side" if has_branch else ""))
    world = World(name, (ext[0] - mg, ext[1] - mg, ext[2] + mg, ext[3] + mg), walls, {"start": start}, desc)
    world.validate()
    layout = OfficeLayout(world, spaces)
    world.routes = {"tour": tour_route(layout)}
    _route_world_check(world, min(ROUTE_CLEARANCE, 0.5 * p.door_width - 0.01))  # door legs: mid-opening
    return layout


def generate_office(rng: np.random.Generator | int, *, params: OfficeParams | None = None) -> World:
    """A random, validated office world; the same seed gives an identical world.

    Args:
        rng: a ``numpy.random.Generator`` (all randomness is drawn from it) or an int seed.
        params: :class:`OfficeParams` (default: its documented defaults).

    The ``start`` pose is in the west end of the main corridor, heading east (+x); the world's
    ``tour`` route (:func:`tour_route`) loops from it through every room.
    """
    return generate_office_layout(rng, params=params).world


# ====================================================================== built-in worlds
OFFICE_DESCRIPTION = (
    "Simulated office after the P-SLAM paper: a 24 m corridor (2 m wide) with six 4 x 5 m rooms on each side "
    "(some mirrored, one double room, one with a closet, one with a partition) and, at its east end, a wing of "
    "seven rooms of the same module along a north-south corridor, barred from the main corridor by three posts "
    "0.4 m apart (narrower than the robot): the lidar sees through, the robot cannot pass, so the wing can only "
    "be glimpsed and predicted. Start at the west end of the corridor.")


def office_layout() -> OfficeLayout:
    """The built-in ``office`` world (``worlds/office.yaml``) and its spaces.

    Building about 31 m × 20 m: main corridor x ∈ [0, 24], y ∈ [9, 11] with rooms of the 4 m × 5 m
    module south (y ∈ [4, 9]) and north (y ∈ [11, 16]); an unreachable wing: corridor
    x ∈ [24, 26], y ∈ [0, 20] behind three 0.1 m posts across the corridor's east end (x = 24,
    gaps 0.4 m: the lidar sees through, the 0.53 m robot cannot pass), five rooms east of it and two west
    of it (beyond the main rows), all of the same module. ``start`` = (1, 10), heading east.
    """
    w, d, cw, dw, off = 4.0, 5.0, 2.0, 0.9, 0.4
    plan = _Plan(0.05)
    colors = iter(_palette(19, 0.07))
    plan.space("corridor", (0, 9, 24, 11), CORRIDOR_COLOR, "corridor")
    plan.space("wing_corridor", (24, 0, 26, 20), CORRIDOR_COLOR, "corridor", reachable=False)
    # the corridor's east end is open onto the wing, barred by three 0.1 m posts (gaps 0.4 m, narrower
    # than the robot): the lidar sees through, the robot cannot pass
    plan.opening((24.0, 9.025), (24.0, 10.975))
    for yc in (9.5, 10.0, 10.5):
        plan.wall([(23.95, yc - 0.05), (24.05, yc - 0.05), (24.05, yc + 0.05), (23.95, yc + 0.05)],
                  EXTERIOR_COLOR, closed=True)
    south = {2: "mirror", 3: "closet", 4: "mirror"}
    for j in range(6):
        v = south.get(j, "room")
        _add_room(plan, f"S{j}", _frame_south(9.0), j * w, w, d, next(colors), "closet" if v == "closet" else "room",
                  door_low=v != "mirror", door_width=dw, door_offset=off, mirrored=v == "mirror")
    north = [("N0", 0, 1, "room", True), ("N1-2", 1, 2, "double", True), ("N3", 3, 1, "room", True),
             ("N4", 4, 1, "room", False), ("N5", 5, 1, "partition", True)]
    for name, j, span, kind, low in north:
        _add_room(plan, name, _frame_north(11.0), j * w, span * w, d, next(colors), kind, door_low=low,
                  door_width=dw, door_offset=off, mirrored=not low)
    for j in range(5):  # wing, east of its corridor
        low = j not in (1, 3)
        _add_room(plan, f"E{j}", _frame_east(26.0), j * w, w, d, next(colors), "room", door_low=low,
                  door_width=dw, door_offset=off, reachable=False, mirrored=not low)
    for name, u0 in (("W0", 0.0), ("W1", 16.0)):  # wing, west of its corridor, beyond the main rows
        _add_room(plan, name, _frame_west(24.0), u0, w, d, next(colors), "room", door_low=True,
                  door_width=dw, door_offset=off, reachable=False)
    walls, spaces, ext = plan.build()
    world = World("office", (ext[0] - 1.0, ext[1] - 1.0, ext[2] + 1.0, ext[3] + 1.0), walls,
                  {"start": Pose2D(1.0, 10.0, 0.0)}, OFFICE_DESCRIPTION)
    world.validate()
    layout = OfficeLayout(world, spaces)
    # "corridor": straight from start to the posts, never entering a room (a baseline for explorers)
    world.routes = {"tour": tour_route(layout), "corridor": np.array([[1.0, 10.0], [23.4, 10.0]])}
    _route_world_check(world)
    return layout


def office_world() -> World:
    """The built-in ``office`` world (see :func:`office_layout`)."""
    return office_layout().world


L_CORRIDOR_DESCRIPTION = (
    "The Pioneer 3-DX experiment: an L-shaped corridor 2 m wide, legs 20 m (east) and 15 m (north), with 1 m "
    "wide door recesses every 4 m along both walls, alternating sides every 2 m (0.5 m deep in the outer "
    "walls, 0.3 m in the inner walls). A = start at the west end heading east, B at the corner heading north, "
    "C at the north end.")


def l_corridor_layout() -> OfficeLayout:
    """The built-in ``l_corridor`` world (``worlds/l_corridor.yaml``) and its spaces.

    Leg 1: x ∈ [0, 20], y ∈ [0, 2]; leg 2: x ∈ [18, 20], y ∈ [2, 15] (wall centre lines).
    Door recesses 1 m wide: south wall at x = 2, 6, 10, 14 (0.5 m deep), north wall at x = 4, 8,
    12, 16 (0.3 m), east wall at y = 4, 8, 12 (0.5 m), west wall at y = 6, 10, 14 (0.3 m).
    Poses ``A`` = ``start`` (1, 1, 0°), ``B`` (19, 1, 90°), ``C`` (19, 14, 90°).
    """
    plan = _Plan(0.05)
    h = plan.h
    plan.space("leg1", (0, 0, 20, 2), CORRIDOR_COLOR, "corridor")
    plan.space("leg2", (18, 2, 20, 15), CORRIDOR_COLOR, "corridor")
    plan.opening((18 + h, 2), (20 - h, 2))
    rw, outer, inner = 1.0, 0.5, 0.3
    recesses = ([(f"south{i}", (c - rw / 2, -outer, c + rw / 2, 0.0)) for i, c in enumerate((2, 6, 10, 14))]
                + [(f"north{i}", (c - rw / 2, 2.0, c + rw / 2, 2.0 + inner)) for i, c in enumerate((4, 8, 12, 16))]
                + [(f"east{i}", (20.0, c - rw / 2, 20.0 + outer, c + rw / 2)) for i, c in enumerate((4, 8, 12))]
                + [(f"west{i}", (18.0 - inner, c - rw / 2, 18.0, c + rw / 2)) for i, c in enumerate((6, 10, 14))])
    for name, (x0, y0, x1, y1) in recesses:
        plan.space(name, (x0, y0, x1, y1), DOOR_COLOR, "recess")
        if name.startswith("south"):
            plan.opening((x0 + h, 0.0), (x1 - h, 0.0))
        elif name.startswith("north"):
            plan.opening((x0 + h, 2.0), (x1 - h, 2.0))
        elif name.startswith("east"):
            plan.opening((20.0, y0 + h), (20.0, y1 - h))
        else:
            plan.opening((18.0, y0 + h), (18.0, y1 - h))
    walls, spaces, ext = plan.build()
    a = Pose2D(1.0, 1.0, 0.0)
    poses = {"start": a, "A": a, "B": Pose2D(19.0, 1.0, math.pi / 2), "C": Pose2D(19.0, 14.0, math.pi / 2)}
    world = World("l_corridor", (ext[0] - 1.0, ext[1] - 1.0, ext[2] + 1.0, ext[3] + 1.0), walls, poses,
                  L_CORRIDOR_DESCRIPTION)
    abc = np.array([[p.x, p.y] for p in (poses["A"], poses["B"], poses["C"])])  # the corridor centre line
    world.routes = {"A_to_C": abc, "A_to_C_and_back": np.vstack([abc, abc[-2::-1]])}
    _route_world_check(world)
    return OfficeLayout(world, spaces)


def l_corridor_world() -> World:
    """The built-in ``l_corridor`` world (see :func:`l_corridor_layout`)."""
    return l_corridor_layout().world


BUILTIN = {"office": office_world, "l_corridor": l_corridor_world}


def write_world(world: World, path: str | Path, header: str = "") -> Path:
    """Save ``world`` (YAML or JSON by suffix) with an optional ``#`` comment header (YAML only)."""
    path = Path(world.save(path))
    if header and path.suffix in (".yaml", ".yml"):
        wrapped = [w for ln in header.strip().splitlines() for w in (textwrap.wrap(ln, 96) or [""])]
        lines = "".join(f"# {ln}".rstrip() + "\n" for ln in wrapped)
        path.write_text(lines + path.read_text())
    return path


def _header(world: World, how: str) -> str:
    segs = len(world.segments())
    x0, y0, x1, y1 = world.bounds
    routes = ", ".join(f"{k} ({len(r)} waypoints, {np.linalg.norm(np.diff(r, axis=0), axis=1).sum():.1f} m)"
                       for k, r in world.routes.items())
    return (f"pslam world '{world.name}': {len(world.walls)} walls, {segs} segments, "
            f"bounds {x1 - x0:g} m x {y1 - y0:g} m.\n"
            + (f"Routes: {routes}.\n" if routes else "") +
            "Units: metres, headings in degrees CCW from +x (world frame: x east, y north).\n"
            "Walls are drawn by their faces (5 cm apart); each room's faces carry the room's colour.\n"
            f"Generated by `{how}`; edit the generator rather than this file.\n"
            "See worlds/README.md for the format and the layout of the built-in worlds.")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pslam.sim.world.generator",
                                 description="Write the built-in worlds or a random office world.")
    ap.add_argument("--write-builtin", action="store_true",
                    help=f"regenerate {', '.join(BUILTIN)} in {WORLDS_DIR} (or --dir)")
    ap.add_argument("--dir", type=Path, default=WORLDS_DIR, help="output folder of --write-builtin")
    ap.add_argument("--seed", type=int, help="seed of a random office")
    ap.add_argument("--out", type=Path, help="output file (.yaml or .json) of the random office")
    args = ap.parse_args(argv)
    if not args.write_builtin and args.seed is None:
        ap.error("nothing to do: give --write-builtin and/or --seed N --out FILE")
    if args.out is not None and args.seed is None:
        ap.error("--out needs --seed N")
    if args.write_builtin:
        args.dir.mkdir(parents=True, exist_ok=True)
        for name, fn in BUILTIN.items():
            world = fn()
            path = write_world(world, args.dir / f"{name}.yaml",
                               _header(world, "python -m pslam.sim.world.generator --write-builtin"))
            print(f"wrote {path} ({len(world.segments())} segments)")
    if args.seed is not None:
        out = args.out or Path(f"office_seed{args.seed}.yaml")
        world = generate_office(args.seed)
        write_world(world, out, _header(world, f"python -m pslam.sim.world.generator --seed {args.seed}"))
        print(f"wrote {out} ({len(world.segments())} segments)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
