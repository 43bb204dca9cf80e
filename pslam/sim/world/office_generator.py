"""Procedural office worlds: :class:`OfficeParams`, :func:`generate_office` and
:func:`generate_office_layout` (the world plus the rooms' rectangles, for tests and analysis).

All lengths are metres, in the world frame (x east, y north); poses are :class:`Pose2D`. The
walls are built by :class:`pslam.sim.world.layout.Plan` (wall faces, doors, see its module) and
every generated world carries a ``tour`` route (:func:`pslam.sim.world.tours.tour_route`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from pslam.core.geometry import Pose2D
from pslam.sim.world.layout import (
    CORRIDOR_COLOR,
    EPS,
    EXTERIOR_COLOR,
    OfficeLayout,
    Plan,
    add_room,
    frame_east,
    frame_north,
    frame_south,
    frame_west,
    palette,
    snap,
)
from pslam.sim.world.tours import ROUTE_CLEARANCE, check_routes, tour_route
from pslam.sim.world.world import World

_RANGE_FIELDS = ("rooms_per_side", "room_width", "room_depth", "branch_rooms")


@dataclass(frozen=True)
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
        for f in fields(self):  # YAML/JSON configs give lists: store tuples (frozen: via object.__setattr__)
            v = getattr(self, f.name)
            if isinstance(v, list):
                object.__setattr__(self, f.name, tuple(v))
            elif f.name in _RANGE_FIELDS and isinstance(v, (int, float)) and not isinstance(v, bool):
                object.__setattr__(self, f.name, (v, v))  # a single value fixes the range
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
        return snap(round(v / q) * q)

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

    rows = [("S", frame_south(y_s), ds, row_slots(False)), ("N", frame_north(y_n), dn, row_slots(True))]
    if has_branch:
        yb = y_n + dn  # branch rooms start above the north row
        rows += [("BW", frame_west(xk), dn, [[yb + j * w, w, "room"] for j in range(m)]),
                 ("BE", frame_east(xk + cw), dn, [[yb + j * w, w, "room"] for j in range(m)])]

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
                if choice == 0 and nxt is not None and nxt[2] == "room" and abs(nxt[0] - (u0 + width)) < EPS:
                    sk, width, span = "double", width + nxt[1], 2
                    name = f"{row}{j}-{j + 1}"
                else:
                    sk = "closet" if choice == 1 else "partition"
            mirrored = bool(rng.random() < p.p_mirror)
            rooms.append((name, frame, u0, width, depth, sk, module_door_low != mirrored, mirrored))
            j += span

    colors = palette(len(rooms), hue0)
    plan = Plan(p.wall_thickness)
    plan.space("corridor", (0.0, y_s, length, y_n), p.corridor_color, "corridor")
    if has_branch:
        plan.space("branch", (xk, y_n, xk + cw, y_n + dn + m * w), p.corridor_color, "corridor")
        plan.opening((xk + plan.h, y_n), (xk + cw - plan.h, y_n))
    for (name, frame, u0, width, depth, sk, door_low, mirrored), color in zip(rooms, colors):
        add_room(plan, name, frame, u0, width, depth, color, sk, door_low, p.door_width, p.door_offset,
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
    check_routes(world, min(ROUTE_CLEARANCE, 0.5 * p.door_width - 0.01))  # door legs: mid-opening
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
