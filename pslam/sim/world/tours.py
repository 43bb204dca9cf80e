"""Scripted routes through a layout: the ``tour`` of the built-in office and of generated offices.

All lengths are metres, in the world frame (x east, y north); routes are ``(W, 2)`` waypoint
arrays driven leg by leg (e.g. by :class:`pslam.sim.drivers.WaypointFollower`).

* :func:`tour_route`: a closed route from ``start`` through every reachable room of a layout;
* :func:`check_routes`: validate a world's routes with the larger :data:`ROUTE_CLEARANCE` the
  generated routes keep, then with the loader's default.
"""
from __future__ import annotations

import numpy as np

from pslam.core.geometry import point_segment_distance
from pslam.sim.world.layout import EPS, OfficeLayout, Rect, Space
from pslam.sim.world.world import World, segment_segment_distance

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
    normal = np.array([0.0, 1.0]) if abs(door[1] - door[3]) < EPS else np.array([1.0, 0.0])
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


def check_routes(world: World, clearance: float = ROUTE_CLEARANCE) -> None:
    """Validate ``world``'s routes with the generator's larger ``clearance`` (legs keep room for
    tracking error), then with the loader's default."""
    World(world.name, world.bounds, world.walls, {}, source=f"routes of world '{world.name}'",
          routes=world.routes).validate(clearance)
    world.validate()
