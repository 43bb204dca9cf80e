"""Loop-closure search: a known relative pose found; a shifted copy of a periodic corridor rejected;
a seeded graph-backend run on the first scans of a real log."""
import numpy as np
import pytest

from pslam.agent.slam.loop_closure import LoopClosureConfig, build_submap, match
from pslam.core.geometry import relative_pose
from synthetic import SegmentWorld

ANGLES = np.linspace(-np.pi / 2, np.pi / 2, 181)


def _points(world, pose, max_range=30.0):
    r = world.raycast(pose, ANGLES, max_range)
    ok = r < max_range
    return np.stack([r[ok] * np.cos(ANGLES[ok]), r[ok] * np.sin(ANGLES[ok])], 1)


def _submap(world, poses, config):
    return build_submap(0, len(poses) - 1, poses, [_points(world, p) for p in poses], config)


def _box_rooms_case():
    """A submap of the box rooms drawn from 11 poses, and a query's points with its true pose in it."""
    world = SegmentWorld.box_rooms()
    config = LoopClosureConfig()
    poses = np.array([[2.0 + 0.3 * k, 4.0, 0.6 * k] for k in range(11)])
    query = np.array([3.5, 3.0, 0.4])
    return _submap(world, poses, config), _points(world, query), relative_pose(poses[0], query), config


def test_finds_known_relative_pose():
    sm, q, truth, config = _box_rooms_case()
    guess = truth + np.array([0.6, -0.4, 0.05])
    r = match(sm, q, guess, 1.5, 0.12, config)
    assert r.accepted, r
    assert np.hypot(*(r.pose[:2] - truth[:2])) < 0.06
    assert abs(r.pose[2] - truth[2]) < 0.01


def _corridor(period=4.0, n=8):
    """A 2 m wide corridor with a door gap in each wall every ``period`` m (periodic structure)."""
    segs = []
    for k in range(n):
        x0 = k * period
        segs += [(x0, 0.0, x0 + period - 1.0, 0.0), (x0, 2.0, x0 + period - 1.0, 2.0),
                 (x0 + period - 1.0, 0.0, x0 + period - 1.0, -1.0),
                 (x0 + period - 1.0, 2.0, x0 + period - 1.0, 3.0)]
    return SegmentWorld(segs)


def test_rejects_shifted_periodic_corridor():
    world = _corridor()
    config = LoopClosureConfig()
    poses = np.array([[6.0 + 0.5 * k, 1.0, 0.0] for k in range(29)])
    sm = _submap(world, poses, config)
    query = np.array([14.0, 1.0, 0.0])
    truth = relative_pose(poses[0], query)
    # the true place and the place one period back both lie in the window: ambiguous, rejected
    guess = truth + np.array([-2.0, 0.0, 0.0])
    r = match(sm, _points(world, query, 6.0), guess, 3.0, 0.05, config)
    assert not r.accepted and r.reason == "ambiguous"
    # with a window that holds only the true peak (smaller than the exclusion radius) it is found
    r = match(sm, _points(world, query, 6.0), truth + np.array([0.2, 0.1, 0.02]), 0.4, 0.05, config)
    assert r.accepted and np.hypot(*(r.pose[:2] - truth[:2])) < 0.06


def test_graph_backend_on_real_log(carmen_dir):
    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.eval.metrics import trajectory_scores
    from pslam.eval.runs import run_log
    from pslam.io.carmen import read_carmen
    from pslam.io.tum import read_tum

    log = read_carmen(carmen_dir / "intel-noisy.log.gz", max_scans=300)
    ref = read_tum(carmen_dir / "intel-ref.tum")
    r = run_log(log, RBPFConfig(n_particles=4), seed=0, backend="graph")
    sc = trajectory_scores(r.timestamps, r.poses, ref.timestamps, ref.poses)
    assert len(r.poses) == 300
    assert r.extra["backend"]["loop_edges"] > 0
    assert sc.ate_m < 0.3
    grid = r.slam.best_map
    assert grid.occupied().any()
    # the back end's worker process changes nothing
    from pslam.agent.slam.graph_backend import BackendConfig
    fg = run_log(log, RBPFConfig(n_particles=4), seed=0, backend="graph",
                 backend_config=BackendConfig(background=False))
    assert np.array_equal(fg.poses, r.poses) and np.array_equal(fg.online_poses, r.online_poses)
    from pslam.agent.slam.backend_worker import can_fork
    assert r.extra["backend"]["worker"] == ("process" if can_fork() else "in line")
    assert fg.extra["backend"]["worker"] == "in line"


def test_backend_rejects_unknown_name():
    from pslam.eval.runs import run_log
    with pytest.raises(ValueError):
        run_log(None, backend="nope")


def test_max_pyramid_equals_dilations_by_growing_blocks():
    """Level h of the branch-and-bound's pyramid is the max over 2^h × 2^h blocks (a dilation with
    that block anchored at its corner, zero beyond the padded grid), bit for bit."""
    import cv2

    from pslam.agent.slam.loop_closure import _pyramid

    rng = np.random.default_rng(0)
    for shape in [(37, 53), (3, 5), (130, 70)]:
        grid = (np.exp(-rng.uniform(0, 5, shape)) * (rng.random(shape) < 0.3)).astype(np.float32)
        levels = 7
        K = 1 << levels
        base = cv2.copyMakeBorder(grid, K, K, K, K, cv2.BORDER_CONSTANT, value=0.0)
        pyr = _pyramid(grid, levels)
        for h in range(levels + 1):
            k = 1 << h
            want = cv2.dilate(base, np.ones((k, k), np.uint8), anchor=(0, 0), borderType=cv2.BORDER_CONSTANT,
                              borderValue=0.0)[:shape[0] + K, :shape[1] + K]
            assert np.array_equal(pyr[h], want), (shape, h)


def _corridor_backend(same_submap: bool):
    """A back end with 40 nodes 1 m apart along x and one old submap anchored at node 0."""
    from types import SimpleNamespace

    from pslam.agent.slam.graph_backend import BackendConfig, GraphBackend
    gb = GraphBackend(BackendConfig(verify_same_submap=same_submap))
    for i in range(40):
        gb.graph.add_node(np.array([float(i), 0.0, 0.0]))
        gb.travel.append(float(i))
    return gb, SimpleNamespace(first=0, rel=np.zeros((1, 3)))


@pytest.mark.parametrize("same_submap", [True, False])
def test_a_large_correction_is_confirmed_by_a_later_disjoint_query_to_the_same_submap(same_submap):
    from pslam.core.geometry import compose, relative_pose
    gb, sm = _corridor_backend(same_submap)
    correction = np.array([2.0, 0.3, 0.02])        # the map frame is off by this (beyond verify_xy)
    info = np.eye(3)

    def closure(k, c=correction):
        return relative_pose(gb.graph.poses[sm.first], compose(c, gb.graph.poses[k]))

    gb._verify(20, sm, closure(20), info)
    assert gb.n_closures == 0 and len(gb._tentative) == 1
    gb._verify(22, sm, closure(22), info)           # its query (nodes 19-22) shares nodes with node 20's
    assert gb.n_closures == 0
    gb._verify(26, sm, closure(26, correction + [0.5, 0, 0]), info)   # disjoint, but disagrees by 0.5 m
    assert gb.n_closures == 0
    gb._verify(30, sm, closure(30), info)           # disjoint and agreeing
    assert gb.n_closures == (2 if same_submap else 0)


@pytest.mark.parametrize("candidates, second, confirmed", [(True, 20, True), (False, 20, False),
                                                         (True, 6, False)])
def test_a_large_correction_is_confirmed_by_another_pass_in_the_same_search(candidates, second, confirmed,
                                                                          monkeypatch):
    """A held closure is checked against the search's next candidate at once
    (``BackendConfig.verify_candidates``; at the end of a log there may be no later query), if
    that submap maps the place on another pass (>= ``min_loop_travel`` apart), not on the same;
    a disagreeing one would be dropped, not held."""
    from types import SimpleNamespace

    import pslam.agent.slam.closure_search as search
    import pslam.agent.slam.graph_backend as gbm
    from pslam.agent.slam.loop_closure import MatchResult
    from pslam.core.geometry import compose, relative_pose
    gb = gbm.GraphBackend(gbm.BackendConfig(verify_candidates=candidates, background=False))
    for i in range(40):
        gb.graph.add_node(np.array([float(i), 0.0, 0.0]))
        gb.travel.append(float(i))
    correction = np.array([0.4, 0.2, 0.07])       # 4 deg: beyond verify_theta, held alone
    # two old submaps over the place of node 39 (anchors 0 and `second`), one too recent
    gb.submaps = [SimpleNamespace(first=a, last=a + 5, centre=np.array([39.0, 0.0]), radius=5.0,
                                  rel=np.zeros((1, 3)), drop_tables=lambda: None) for a in (0, second, 30)]
    calls = []

    def fake_match(sm, q, guess, wxy, wth, cc):
        calls.append(sm.first)
        pose = relative_pose(gb.graph.poses[sm.first], compose(correction, gb.graph.poses[39]))
        return MatchResult(pose, 0.9, float("nan"), True, "ok")

    monkeypatch.setattr(search, "match", fake_match)
    monkeypatch.setattr(gb, "_query", lambda k: (np.zeros((1, 2)), None))
    monkeypatch.setattr(gb, "_refined", lambda sm, surf, pose: (pose, np.eye(3)))
    gb._search(39)
    assert calls == ([0, second] if confirmed else [0])      # a neighbour on the same pass: not tried
    assert gb.n_closures == (2 if confirmed else 0)
    assert len(gb._tentative) == (0 if confirmed else 1)


def test_an_ambiguous_match_along_a_plain_corridor_fixes_only_heading_and_the_cross_position():
    """In a featureless corridor the match is ambiguous along it; the closure keeps the guess's
    position along the axis and carries no information along it, but corrects the position across
    the corridor and the heading (``BackendConfig.corridor_closures``)."""
    from pslam.agent.slam.graph_backend import BackendConfig, GraphBackend

    world = SegmentWorld([(-5.0, 0.0, 60.0, 0.0), (-5.0, 2.0, 60.0, 2.0)])
    gb = GraphBackend(BackendConfig(background=False))
    for k in range(60):                               # nodes every 0.4 m along the corridor's axis
        pose = np.array([0.4 * k, 1.0, 0.0])
        r = world.raycast(pose, ANGLES, 30.0)
        gb._add_node(pose if k == 0 else None, np.array([0.4, 0.0, 0.0]), r, ANGLES, 30.0, float(k))
    sm = gb.submaps[0]
    k = 12
    q, surf = gb._query(k)
    truth = relative_pose(gb.graph.poses[sm.first], gb.graph.poses[k])
    guess = truth + np.array([0.7, 0.12, 0.012])      # 0.7 m along, 0.12 m across, 0.7 deg
    r = match(sm, q, guess, 1.5, 0.05, gb.config.closure)
    assert not r.accepted and r.reason == "ambiguous"
    pose, info = gb._along_corridor(sm, surf, r, guess)
    assert pose is not None
    assert abs(pose[0] - guess[0]) < 1e-6            # along the axis: the guess's
    assert abs(pose[1] - truth[1]) < 0.02 and abs(pose[2] - truth[2]) < 0.003
    assert abs(info[0, 0]) < 1e-6 * info[1, 1]       # no information along the axis (heading 0)
    assert info[1, 1] > 100 and info[2, 2] > 100


def _out_and_back(direct: bool, turn_error: float):
    """A back end run along a plain corridor, 14 m out and back, the filter's turn at the far end
    off by ``turn_error`` rad (so the way back is rotated about the turn point); closures only
    against the outbound submaps, ambiguous along the corridor."""
    from pslam.agent.slam.graph_backend import BackendConfig, GraphBackend
    from pslam.core.geometry import compose

    world = SegmentWorld([(-5.0, 0.0, 60.0, 0.0), (-5.0, 2.0, 60.0, 2.0)])
    gb = GraphBackend(BackendConfig(background=False, corridor_direct=direct))
    out = [np.array([0.4 * k, 1.0, 0.0]) for k in range(36)]
    back = [np.array([14.0 - 0.4 * k, 1.0, np.pi]) for k in range(1, 33)]
    poses = out + back
    for k, pose in enumerate(poses):
        r = world.raycast(pose, ANGLES, 30.0)
        z = None if k == 0 else relative_pose(poses[k - 1], pose)
        if k == len(out):
            z = compose(z, np.array([0.0, 0.0, turn_error]))
        gb._add_node(pose if k == 0 else None, z, r, ANGLES, 30.0, float(k))
    return gb


@pytest.mark.parametrize("direct", [True, False])
def test_a_corridor_closure_that_agrees_with_the_estimate_enters_at_once(direct):
    """``BackendConfig.corridor_direct``: a corridor closure whose correction is within
    ``agree_xy`` / ``agree_theta`` enters the graph at once; otherwise it is held, and two corridor
    closures never confirm each other, so on a plain corridor nothing enters."""
    gb = _out_and_back(direct, 0.01)
    assert gb.n_corridor > 0
    assert (gb.n_closures > 0) == direct
    assert gb.n_rejected["unverified"] == (0 if direct else gb.n_corridor)
    gb._optimize()
    last = gb.graph.poses[-1]                       # truth (1.2, 1.0, pi); the filter's: 0.12 m, 0.01 rad off
    err = (abs(last[1] - 1.0), abs(np.angle(np.exp(1j * (last[2] - np.pi)))))
    assert (err[0] < 0.02 and err[1] < 0.002) if direct else (err[0] > 0.1 and err[1] > 0.008)


def test_a_corridor_closure_with_a_large_correction_is_held():
    gb = _out_and_back(True, 0.05)                   # 2.9 deg: beyond agree_theta
    assert gb.n_corridor > 0 and gb.n_closures == 0


def test_refitting_a_loop_edge_against_the_optimised_map_removes_its_error():
    """``BackendConfig.refit_rounds``: a loop edge made 1 deg / 4 cm off (as against a distorted
    submap) is refined again against its submap re-rendered at the given poses, and comes back to
    the true relative pose; a corridor closure's edge is left as it is."""
    from pslam.agent.slam.graph_backend import BackendConfig, GraphBackend
    from pslam.agent.slam.pose_graph import LOOP
    from pslam.core.geometry import wrap_angle

    world = SegmentWorld.box_rooms()
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    gb = GraphBackend(BackendConfig(background=False))
    poses = [np.array([1.5 + 0.3 * k, 1.2, 0.0]) for k in range(14)]        # east along the south side
    poses += [np.array([5.4, 1.2 + 0.3 * k, np.pi / 2]) for k in range(1, 8)]   # a turn north
    poses += [np.array([5.4 - 0.3 * k, 3.3, np.pi]) for k in range(1, 13)]      # and back west
    prev = None
    for k, p in enumerate(poses):
        z = np.zeros(3) if prev is None else relative_pose(prev, p)
        gb._add_node(p if k == 0 else None, z, world.raycast(p, angles, 30.0), angles, 30.0, float(k))
        prev = p
    gb.submaps = [build_submap(0, 13, gb.graph.poses, gb.points, gb.config.closure, gb.surfels)]   # the way east
    P = gb.graph.poses.copy()
    k = len(poses) - 1
    truth = relative_pose(P[5], P[k])
    off = truth + np.array([0.04, -0.03, np.radians(1.0)])
    gb.graph.add_edge(5, k, off, np.eye(3), LOOP)
    gb.graph.add_edge(6, k, off, np.eye(3), LOOP)
    gb._corridor_loops.add((6, k))
    assert gb._refit_loops(P) == 1
    e = gb.graph.n_edges - 2
    z = gb.graph._z[e]
    assert np.hypot(*(z[:2] - truth[:2])) < 0.01 and abs(wrap_angle(z[2] - truth[2])) < np.radians(0.1)
    assert gb.graph._info[e][2, 2] > 1.0                                 # the new fit's information
    assert np.array_equal(gb.graph._z[e + 1], off)                      # the corridor edge: untouched


def test_a_best_pose_on_the_window_edge_is_flagged_and_found_in_a_wider_window():
    """A peak just beyond the angular window shows as a best pose on its edge (``MatchResult.edge``);
    the search then matches once more in a window twice as wide (``ClosureSearch._search``)."""
    sm, q, truth, config = _box_rooms_case()
    guess = truth + np.array([0.0, 0.0, 0.13])
    r = match(sm, q, guess, 1.0, 0.12, config)
    assert r.edge and abs(r.pose[2] - truth[2]) > 0.005
    r = match(sm, q, guess, 2.0, 0.24, config)
    assert not r.edge and r.accepted and abs(r.pose[2] - truth[2]) < 0.01


def test_search_widens_the_window_once_when_the_best_pose_is_on_its_edge(monkeypatch):
    from types import SimpleNamespace

    import pslam.agent.slam.closure_search as search
    import pslam.agent.slam.graph_backend as gbm
    from pslam.agent.slam.loop_closure import MatchResult
    gb = gbm.GraphBackend(gbm.BackendConfig(background=False))
    for i in range(40):
        gb.graph.add_node(np.array([float(i), 0.0, 0.0]))
        gb.travel.append(float(i))
    gb.submaps = [SimpleNamespace(first=0, last=5, centre=np.array([39.0, 0.0]), radius=5.0,
                                  rel=np.zeros((1, 3)), drop_tables=lambda: None)]
    windows = []

    def fake_match(sm, q, guess, wxy, wth, cc):
        windows.append((wxy, wth))
        return MatchResult(np.asarray(guess, float), 0.9, float("nan"), True, "ok", edge=True)

    monkeypatch.setattr(search, "match", fake_match)
    monkeypatch.setattr(gb, "_query", lambda k: (np.zeros((1, 2)), None))
    gb._search(39)
    assert len(windows) == 2 and np.allclose(windows[1], 2 * np.array(windows[0]))
    assert gb.n_rejected["edge"] == 1 and gb.n_closures == 0      # still on the edge: rejected


def test_a_closure_narrows_the_search_window_only_near_where_it_closed():
    """The drift travel between node k and a submap runs along the path or through loop edges (each
    counting ``settled_travel``): a short loop closed on the way back leaves the window of a
    submap hundreds of metres back as wide as before."""
    from types import SimpleNamespace

    from pslam.agent.slam.graph_backend import BackendConfig, GraphBackend
    from pslam.agent.slam.pose_graph import LOOP
    gb = GraphBackend(BackendConfig(background=False, settled_travel=20.0))
    for i in range(101):
        gb.graph.add_node(np.array([float(i), 0.0, 0.0]))
        gb.travel.append(float(i))
    gb.submaps = [SimpleNamespace(first=a, last=a + 5) for a in (0, 40, 80)]
    assert np.allclose(gb._drift_travel(100), [95, 55, 15])
    gb.graph.add_edge(80, 95, np.zeros(3), np.eye(3), LOOP)           # a short loop, late on
    assert np.allclose(gb._drift_travel(100), [95, 55, 15])           # (5 + 20 + 0 > 15 for submap 80)
    gb.graph.add_edge(2, 90, np.zeros(3), np.eye(3), LOOP)            # back at the start
    assert np.allclose(gb._drift_travel(100), [30, 55, 15])           # 10 + 20 + 0; submap 40: 68 > 55
    w_xy, w_th = gb._windows(100)
    cc = gb.config.closure
    assert np.isclose(w_xy[0], cc.window_xy_min + cc.drift_xy * 30)


def test_a_held_closure_is_confirmed_after_the_graph_moved_both_nodes():
    """Closures entered between a held closure and its confirmation move the recent nodes; the
    held one's corrected pose is carried on by the graph as it is now, so a right second closure
    still agrees with it."""
    from pslam.core.geometry import compose, relative_pose
    gb, sm = _corridor_backend(True)
    correction = np.array([2.0, 0.3, 0.02])
    info = np.eye(3)

    def closure(k):
        return relative_pose(gb.graph.poses[sm.first], compose(correction, gb.graph.poses[k]))

    z20, z30 = closure(20), closure(30)
    gb._verify(20, sm, z20, info)
    assert gb.n_closures == 0
    moved = np.array([0.5, -0.4, 0.05])             # a re-optimisation moves nodes 15-39 together
    gb.graph.poses[15:] = [compose(moved, p) for p in gb.graph.poses[15:]]
    gb._verify(30, sm, z30, info)
    assert gb.n_closures == 2


@pytest.mark.parametrize("per_m, confirmed", [(0.0, False), (0.01, True)])
def test_closures_farther_apart_may_disagree_by_the_drift_between_them(per_m, confirmed):
    """Two closures 30 m apart whose corrections differ by 0.45 m (the filter drifted in between)
    confirm each other with ``agree_xy_per_m`` 0.01 (0.3 + 0.3 m), not with 0."""
    from types import SimpleNamespace

    from pslam.agent.slam.graph_backend import BackendConfig, GraphBackend
    from pslam.core.geometry import compose, relative_pose
    gb = GraphBackend(BackendConfig(agree_xy_per_m=per_m, background=False))
    for i in range(60):
        gb.graph.add_node(np.array([float(i), 0.0, 0.0]))
        gb.travel.append(float(i))
    a, b = (SimpleNamespace(first=f, rel=np.zeros((1, 3))) for f in (0, 5))
    correction = np.array([2.0, 0.3, 0.02])

    def closure(sm, k, c=correction):
        return relative_pose(gb.graph.poses[sm.first], compose(c, gb.graph.poses[k]))

    gb._verify(20, a, closure(a, 20), np.eye(3))
    gb._verify(50, b, closure(b, 50, correction + [0.45, 0.0, 0.0]), np.eye(3))
    assert gb.n_closures == (2 if confirmed else 0)
