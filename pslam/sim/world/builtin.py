"""The built-in worlds: the builders of ``office.yaml`` and ``l_corridor.yaml`` (package data in
``pslam/sim/world/data``) and :func:`write_builtin`, which regenerates those files.

All lengths are metres, in the world frame (x east, y north); poses are :class:`Pose2D`.

* :func:`office_layout` / :func:`office_world`: the simulated office of the P-SLAM paper (Chang,
  Lee, Lu, Hu, "P-SLAM: Simultaneous Localization and Mapping With Environmental-Structure
  Prediction", IEEE T-RO 2007) with a wing that can only be seen, not entered;
* :func:`l_corridor_layout` / :func:`l_corridor_world`: the paper's L-shaped corridor of the
  Pioneer 3-DX experiment;
* :data:`BUILTIN`: name -> builder; :func:`write_builtin` writes them all (the command line is
  ``python -m pslam.cli.regenerate_worlds --write-builtin``).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pslam.core.geometry import Pose2D
from pslam.sim.world.layout import (
    CORRIDOR_COLOR,
    DOOR_COLOR,
    EXTERIOR_COLOR,
    OfficeLayout,
    Plan,
    add_room,
    frame_east,
    frame_north,
    frame_south,
    frame_west,
    palette,
)
from pslam.sim.world.tours import check_routes, tour_route
from pslam.sim.world.world import World
from pslam.sim.world.writer import world_header, write_world

#: The command that regenerates the built-in files (named in their headers).
REGENERATE_COMMAND = "python -m pslam.cli.regenerate_worlds --write-builtin"

OFFICE_DESCRIPTION = (
    "Simulated office after the P-SLAM paper: a 24 m corridor (2 m wide) with six 4 x 5 m rooms on each side "
    "(some mirrored, one double room, one with a closet, one with a partition) and, at its east end, a wing of "
    "seven rooms of the same module along a north-south corridor, barred from the main corridor by three posts "
    "0.4 m apart (narrower than the robot): the lidar sees through, the robot cannot pass, so the wing can only "
    "be glimpsed and predicted. Start at the west end of the corridor.")


def office_layout() -> OfficeLayout:
    """The built-in ``office`` world (``data/office.yaml``) and its spaces.

    Building about 31 m × 20 m: main corridor x ∈ [0, 24], y ∈ [9, 11] with rooms of the 4 m × 5 m
    module south (y ∈ [4, 9]) and north (y ∈ [11, 16]); an unreachable wing: corridor
    x ∈ [24, 26], y ∈ [0, 20] behind three 0.1 m posts across the corridor's east end (x = 24,
    gaps 0.4 m: the lidar sees through, the 0.53 m robot cannot pass), five rooms east of it and two west
    of it (beyond the main rows), all of the same module. ``start`` = (1, 10), heading east.
    """
    w, d, dw, off = 4.0, 5.0, 0.9, 0.4  # module width, depth; door width, offset (corridors: 2 m)
    plan = Plan(0.05)
    colors = iter(palette(19, 0.07))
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
        add_room(plan, f"S{j}", frame_south(9.0), j * w, w, d, next(colors), "closet" if v == "closet" else "room",
                  door_low=v != "mirror", door_width=dw, door_offset=off, mirrored=v == "mirror")
    north = [("N0", 0, 1, "room", True), ("N1-2", 1, 2, "double", True), ("N3", 3, 1, "room", True),
             ("N4", 4, 1, "room", False), ("N5", 5, 1, "partition", True)]
    for name, j, span, kind, low in north:
        add_room(plan, name, frame_north(11.0), j * w, span * w, d, next(colors), kind, door_low=low,
                  door_width=dw, door_offset=off, mirrored=not low)
    for j in range(5):  # wing, east of its corridor
        low = j not in (1, 3)
        add_room(plan, f"E{j}", frame_east(26.0), j * w, w, d, next(colors), "room", door_low=low,
                  door_width=dw, door_offset=off, reachable=False, mirrored=not low)
    for name, u0 in (("W0", 0.0), ("W1", 16.0)):  # wing, west of its corridor, beyond the main rows
        add_room(plan, name, frame_west(24.0), u0, w, d, next(colors), "room", door_low=True,
                  door_width=dw, door_offset=off, reachable=False)
    walls, spaces, ext = plan.build()
    world = World("office", (ext[0] - 1.0, ext[1] - 1.0, ext[2] + 1.0, ext[3] + 1.0), walls,
                  {"start": Pose2D(1.0, 10.0, 0.0)}, OFFICE_DESCRIPTION)
    world.validate()
    layout = OfficeLayout(world, spaces)
    # "corridor": straight from start to the posts, never entering a room (a baseline for explorers)
    world.routes = {"tour": tour_route(layout), "corridor": np.array([[1.0, 10.0], [23.4, 10.0]])}
    check_routes(world)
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
    """The built-in ``l_corridor`` world (``data/l_corridor.yaml``) and its spaces.

    Leg 1: x ∈ [0, 20], y ∈ [0, 2]; leg 2: x ∈ [18, 20], y ∈ [2, 15] (wall centre lines).
    Door recesses 1 m wide: south wall at x = 2, 6, 10, 14 (0.5 m deep), north wall at x = 4, 8,
    12, 16 (0.3 m), east wall at y = 4, 8, 12 (0.5 m), west wall at y = 6, 10, 14 (0.3 m).
    Poses ``A`` = ``start`` (1, 1, 0°), ``B`` (19, 1, 90°), ``C`` (19, 14, 90°).
    """
    plan = Plan(0.05)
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
    check_routes(world)
    return OfficeLayout(world, spaces)


def l_corridor_world() -> World:
    """The built-in ``l_corridor`` world (see :func:`l_corridor_layout`)."""
    return l_corridor_layout().world


BUILTIN = {"office": office_world, "l_corridor": l_corridor_world}


def write_builtin(directory: str | Path) -> list[Path]:
    """Write every :data:`BUILTIN` world as ``<directory>/<name>.yaml`` with its comment header.

    Each file is written atomically (a temporary file in ``directory``, then ``os.replace``), so
    a file holds either its old content or the whole new one. ``directory`` is created if
    missing. Returns the paths written, in :data:`BUILTIN` order.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, build in BUILTIN.items():
        world = build()
        paths.append(write_world(world, directory / f"{name}.yaml", world_header(world, REGENERATE_COMMAND)))
    return paths
