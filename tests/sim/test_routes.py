"""Named scripted routes in world files: parsing/validation, the built-in and generated routes,
and driving them with WaypointFollower (collision-free, every reachable room entered)."""
import numpy as np
import pytest
import yaml

from pslam.sim.drivers import WaypointFollower
from pslam.sim.slam_env import PSlamEnv
from pslam.sim.world.builtin import l_corridor_layout, office_layout
from pslam.sim.world.loading import load_world
from pslam.sim.world.office_generator import OfficeParams, generate_office_layout
from pslam.sim.world.tours import ROUTE_CLEARANCE
from pslam.sim.world.world import WorldFileError, segment_segment_distance, world_from_dict

# a 10 m x 6 m box with a wall x = 5 from the floor up to y = 4 (pass above it)
BOX = {
    "name": "box",
    "bounds": [-1, -1, 11, 7],
    "poses": {"start": [1, 1, 0]},
    "walls": [{"points": [[0, 0], [10, 0], [10, 6], [0, 6]], "closed": True},
              {"points": [[5, 0], [5, 4]]}],
    "routes": {"tour": [[1, 1], [1, 5], [9, 5], [9, 1]]},
}


def _load(tmp_path, routes, name="routes_world.yaml"):
    d = dict(BOX, routes=routes)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(d))
    return load_world(p)


def _error(tmp_path, routes) -> str:
    with pytest.raises(WorldFileError) as e:
        _load(tmp_path, routes)
    msg = str(e.value)
    assert msg.startswith(str(tmp_path / "routes_world.yaml")), msg
    return msg


# ---------------------------------------------------------------------- format and validation
def test_routes_parse_and_round_trip(tmp_path):
    w = _load(tmp_path, BOX["routes"])
    assert set(w.routes) == {"tour"}
    assert w.routes["tour"].shape == (4, 2) and w.routes["tour"].dtype == float
    assert w.to_dict()["routes"] == {"tour": [[1.0, 1.0], [1.0, 5.0], [9.0, 5.0], [9.0, 1.0]]}
    back = load_world(w.save(tmp_path / "again.yaml"))
    assert back.to_dict() == w.to_dict()
    # no routes: empty mapping, and to_dict leaves the field out
    d = {k: v for k, v in BOX.items() if k != "routes"}
    plain = world_from_dict(d)
    assert plain.routes == {} and "routes" not in plain.to_dict()


def test_error_waypoint_in_wall(tmp_path):
    msg = _error(tmp_path, {"tour": [[1, 1], [1, 5], [5.1, 3], [9, 5]]})
    assert "routes.tour[2]:" in msg and "inside a wall" in msg


def test_error_leg_through_wall(tmp_path):
    msg = _error(tmp_path, {"tour": [[1, 1], [1, 3], [9, 3]]})  # crosses the wall x = 5 at y = 3
    assert "routes.tour[2]:" in msg and "leg from [1]" in msg and "0.000 m" in msg


def test_error_leg_grazing_wall_end(tmp_path):
    # passes 0.2 m above the wall's end (5, 4): both waypoints are clear, the leg is not
    msg = _error(tmp_path, {"tour": [[1, 4.2], [9, 4.2]]})
    assert "routes.tour[1]:" in msg and "0.200 m" in msg
    _load(tmp_path, {"tour": [[1, 4.4], [9, 4.4]]})  # 0.4 m: enough for the 0.267 m robot


def test_error_waypoint_outside_bounds(tmp_path):
    msg = _error(tmp_path, {"tour": [[1, 1], [12, 1]]})
    assert "routes.tour[1]:" in msg and "outside the bounds" in msg


def test_error_too_few_points_and_malformed(tmp_path):
    assert "routes.tour:" in _error(tmp_path, {"tour": [[1, 1]]})
    assert "at least two" in _error(tmp_path, {"tour": [[1, 1]]})
    assert "routes.tour:" in _error(tmp_path, {"tour": "A to B"})
    assert "routes.tour[1][0]:" in _error(tmp_path, {"tour": [[1, 1], ["x", 5]]})
    assert "routes.tour[1]:" in _error(tmp_path, {"tour": [[1, 1], [1, 5, 0]]})
    assert "routes:" in _error(tmp_path, [[1, 1], [1, 5]])


def test_segment_segment_distance():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(0, 3, (20, 4)), rng.uniform(0, 3, (15, 4))
    d = segment_segment_distance(a[:, :2], a[:, 2:], b[:, :2], b[:, 2:])
    t = np.linspace(0, 1, 401)[:, None]
    for i in range(0, 20, 3):
        for j in range(0, 15, 2):
            p = a[i, :2] + t * (a[i, 2:] - a[i, :2])
            q = b[j, :2] + t * (b[j, 2:] - b[j, :2])
            brute = np.linalg.norm(p[:, None] - q[None], axis=-1).min()
            assert brute - 0.01 <= d[i, j] <= brute + 1e-9
    cross = segment_segment_distance([[0, 0]], [[2, 2]], [[0, 2]], [[2, 0]])
    parallel = segment_segment_distance([[0, 0]], [[2, 0]], [[1, 0.5]], [[3, 0.5]])
    assert cross[0, 0] == 0.0 and parallel[0, 0] == pytest.approx(0.5)


# ---------------------------------------------------------------------- built-in routes
def test_builtin_routes():
    office = load_world("office")
    tour = office.routes["tour"]
    start = [office.start.x, office.start.y]
    assert np.allclose(tour[0], start) and np.allclose(tour[-1], start)  # a loop
    lc = load_world("l_corridor")
    abc = np.array([[lc.poses[k].x, lc.poses[k].y] for k in "ABC"])
    assert np.allclose(lc.routes["A_to_C"], abc)
    assert np.allclose(lc.routes["A_to_C_and_back"], np.vstack([abc, abc[-2::-1]]))
    for w in (office, lc):  # the generator keeps a larger margin than the loader checks
        w.validate(clearance=ROUTE_CLEARANCE)


# ---------------------------------------------------------------------- driving the routes
def route_length(route) -> float:
    return float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())


def step_bound(route) -> int:
    """Steps allowed: 20 per metre (0.6 m/s cruise is 16.7) plus 40 per waypoint (stop and turn)."""
    return int(20 * route_length(route) + 40 * len(route))


def drive(world, route):
    """Drive ``route`` with WaypointFollower; (steps, collision steps, true (x, y) trajectory)."""
    env = PSlamEnv(world, config={"noise": False})
    obs, info = env.reset(seed=0)
    follower = WaypointFollower(route)
    steps, collisions, traj = 0, 0, [info["pose"][:2]]
    while not follower.done and steps < step_bound(route):
        obs, _, _, _, info = env.step(follower(obs, info))
        steps += 1
        collisions += info["collision"]
        traj.append(info["pose"][:2])
    return steps, collisions, np.array(traj), follower.done


def rooms_entered(layout, traj) -> tuple[list[str], list[str]]:
    """(names of reachable rooms the trajectory never entered, names of unreachable rooms entered)."""
    def entered(s):
        x0, y0, x1, y1 = s.rect
        return bool(np.any((traj[:, 0] > x0) & (traj[:, 0] < x1) & (traj[:, 1] > y0) & (traj[:, 1] < y1)))
    missed = [s.name for s in layout.rooms if s.reachable and not entered(s)]
    intruded = [s.name for s in layout.rooms if not s.reachable and entered(s)]
    return missed, intruded


def _check_drive(world, name, layout=None):
    route = world.routes[name]
    steps, collisions, traj, done = drive(world, route)
    assert done, f"{world.name}/{name}: not finished within {step_bound(route)} steps"
    assert collisions == 0, f"{world.name}/{name}: {collisions} collision steps"
    assert np.linalg.norm(traj[-1] - route[-1]) < 0.15
    if layout is not None:
        missed, intruded = rooms_entered(layout, traj)
        assert not missed, f"{world.name}/{name}: rooms never entered: {missed}"
        assert not intruded, f"{world.name}/{name}: unreachable rooms entered: {intruded}"
    return steps


@pytest.mark.slow
def test_drive_office_tour():
    world = load_world("office")
    lay = office_layout()
    assert sum(s.reachable for s in lay.rooms) == 11
    _check_drive(world, "tour", lay)


@pytest.mark.parametrize("route", ["A_to_C", "A_to_C_and_back"])
def test_drive_l_corridor(route):
    world = load_world("l_corridor")
    assert world.to_dict() == l_corridor_layout().world.to_dict()
    _check_drive(world, route)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_drive_generated_office_tour(seed):
    lay = generate_office_layout(seed)
    assert "tour" in lay.world.routes
    _check_drive(lay.world, "tour", lay)


def test_generated_tour_covers_branches():
    # an L and a T branch: their rooms are in the tour (waypoints inside every room's rectangle)
    for kind in ("L", "T"):
        lay = generate_office_layout(5, params=OfficeParams(p_branch=1.0, branch_kind=kind))
        tour = lay.world.routes["tour"]
        assert any(s.name.startswith("B") for s in lay.rooms)
        for s in lay.rooms:
            x0, y0, x1, y1 = s.rect
            inside = (tour[:, 0] > x0) & (tour[:, 0] < x1) & (tour[:, 1] > y0) & (tour[:, 1] < y1)
            assert inside.any(), f"{kind}-branch: room {s.name} not in the tour"


def test_follower_returns_to_the_leg():
    # the first waypoint counts as reached 0.35 m off the next leg's line (facing across it): the
    # robot rejoins the line of the leg (3, 1) -> (17, 1) instead of heading straight for its end
    world = load_world("l_corridor")
    env = PSlamEnv(world, config={"noise": False, "start": [3.0, 1.35, 90.0]})
    obs, info = env.reset(seed=0)
    follower = WaypointFollower([[3.0, 1.0], [17.0, 1.0]], tolerance=0.4)
    ys = []
    for _ in range(600):
        obs, _, _, _, info = env.step(follower(obs, info))
        assert not info["collision"]
        if 6.0 < info["pose"][0] < 16.0:
            ys.append(info["pose"][1])
        if follower.done:
            break
    assert follower.done and ys and np.max(np.abs(np.array(ys) - 1.0)) < 0.05
