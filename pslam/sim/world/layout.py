"""Layouts of buildings: rectangular spaces joined by openings, turned into wall faces.

All lengths are metres, in the world frame (x east, y north).

Geometry model. A building is a set of axis-aligned rectangular *spaces* (rooms, corridors,
recesses) laid out on wall *centre lines*. Walls have a thickness (``wall_thickness``, default
5 cm) and are modelled by their *faces*: every space is outlined by a polyline inset by half the
thickness, coloured with that space's colour, so a lidar beam sees the colour of the room it is
in (texture mapping) and a partition between two rooms is two parallel segments. A door is an
opening in a shared centre line: both faces are broken there and closed by half-jambs, so the
clear opening is exactly the door width. The outside of the building is one more outline (the
exterior face of the outer walls). Keep rasters at a resolution ≥ ``wall_thickness`` so that the
two faces of a wall fall in the same or adjacent cells (no free slivers inside walls).

This module is the engine shared by the random offices (:mod:`pslam.sim.world.office_generator`)
and the built-in worlds (:mod:`pslam.sim.world.builtin`):

* :class:`Space` and :class:`OfficeLayout`, the records of a layout;
* :class:`Plan`, which accumulates spaces, openings and extra walls and builds the walls;
* :func:`add_room` and the ``frame_*`` functions, a room on a corridor in corridor-local
  coordinates; :func:`palette`, distinct room colours.
"""
from __future__ import annotations

import colorsys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pslam.sim.world.world import Wall, World

CORRIDOR_COLOR = (128, 128, 128)
EXTERIOR_COLOR = (90, 90, 90)
DOOR_COLOR = (139, 94, 60)
#: Tolerance (m) of coordinate comparisons.
EPS = 1e-7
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
def snap(v: float) -> float:
    """``v`` rounded to micrometres (``+ 0.0`` turns -0.0 into 0.0)."""
    return round(float(v), _ND) + 0.0


def _simplify(points: list[tuple[float, float]], closed: bool) -> list[tuple[float, float]]:
    """Drop repeated points and middle points of straight runs."""
    pts: list[tuple[float, float]] = []
    for p in points:
        p = (snap(p[0]), snap(p[1]))
        if not pts or abs(p[0] - pts[-1][0]) > EPS or abs(p[1] - pts[-1][1]) > EPS:
            pts.append(p)
    if closed and len(pts) > 1 and abs(pts[0][0] - pts[-1][0]) < EPS and abs(pts[0][1] - pts[-1][1]) < EPS:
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


def _side_point(k: int, along: float, across: float) -> tuple[float, float]:
    """The point ``along`` a side running along axis ``k`` (0: x, 1: y) at ``across`` on the other axis."""
    return (along, across) if k == 0 else (across, along)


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
            if ax != axis or abs(cc - c) > EPS:
                continue
            a, b = sorted((a, b))
            if b <= lo + EPS or a >= hi - EPS:
                continue  # on the same line, but another space's part of it
            if a < lo - EPS or b > hi + EPS:
                raise ValueError(f"opening {axis}@{c:g} [{a:g}, {b:g}] does not fit the side [{lo:g}, {hi:g}] "
                                 f"of space {rect}")
            ops.append((a, b))
        ops.sort(reverse=not forward)
        for a, b in ops:
            e1, e2 = (a, b) if forward else (b, a)
            face = p[1 - k]
            seq += [_side_point(k, e1, face), _side_point(k, e1, c), None,
                    _side_point(k, e2, c), _side_point(k, e2, face)]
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
    xs = sorted({snap(v) for r in rects for v in (r[0], r[2])})
    ys = sorted({snap(v) for r in rects for v in (r[1], r[3])})
    ix = {v: i for i, v in enumerate(xs)}
    iy = {v: i for i, v in enumerate(ys)}
    nx, ny = len(xs) - 1, len(ys) - 1
    cov = np.zeros((nx, ny), bool)
    for r in rects:
        cov[ix[snap(r[0])]:ix[snap(r[2])], iy[snap(r[1])]:iy[snap(r[3])]] = True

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


class Plan:
    """Accumulates spaces, openings and extra walls; :meth:`build` turns them into walls."""

    def __init__(self, wall_thickness: float):
        self.h = wall_thickness / 2.0
        self.spaces: list[dict] = []
        self.openings: list[tuple[str, float, float, float]] = []
        self.extra: list[Wall] = []

    def space(self, name: str, rect: Rect, color, kind: str, reachable: bool = True, mirrored: bool = False):
        x0, y0, x1, y1 = (snap(v) for v in rect)
        rect = (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))
        self.spaces.append(dict(name=name, rect=rect, color=tuple(int(v) for v in color), kind=kind,
                                reachable=reachable, mirrored=mirrored))

    def opening(self, p, q) -> None:
        """An opening (door, full-width junction) along an axis-aligned centre-line segment p–q."""
        (px, py), (qx, qy) = (snap(p[0]), snap(p[1])), (snap(q[0]), snap(q[1]))
        if abs(py - qy) < EPS:
            self.openings.append(("h", py, px, qx))
        elif abs(px - qx) < EPS:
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
                if ax == "h":
                    on = (abs(c - y0) < EPS or abs(c - y1) < EPS) and lo < x1 - EPS and hi > x0 + EPS
                else:
                    on = (abs(c - x0) < EPS or abs(c - x1) < EPS) and lo < y1 - EPS and hi > y0 + EPS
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
        extent = (min(r[0] for r in grown), min(r[1] for r in grown),
                  max(r[2] for r in grown), max(r[3] for r in grown))
        return walls, spaces, extent


# ====================================================================== rows of rooms
#: maps room-local (u along the corridor, v from the corridor wall to the back wall) to world
Frame = Callable[[float, float], tuple[float, float]]


def frame_south(y_wall: float) -> Frame:
    """The :data:`Frame` of rooms south of the corridor wall ``y = y_wall``."""
    return lambda u, v: (u, y_wall - v)


def frame_north(y_wall: float) -> Frame:
    """The :data:`Frame` of rooms north of the corridor wall ``y = y_wall``."""
    return lambda u, v: (u, y_wall + v)


def frame_west(x_wall: float) -> Frame:
    """The :data:`Frame` of rooms west of the corridor wall ``x = x_wall``."""
    return lambda u, v: (x_wall - v, u)


def frame_east(x_wall: float) -> Frame:
    """The :data:`Frame` of rooms east of the corridor wall ``x = x_wall``."""
    return lambda u, v: (x_wall + v, u)


def add_room(plan: Plan, name: str, frame: Frame, u0: float, width: float, depth: float, color,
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


def palette(n: int, hue0: float) -> list[tuple[int, int, int]]:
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
