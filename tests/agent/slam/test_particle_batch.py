"""The particle set's batched calls give what one call per particle gives: matching, scoring, mapping."""

import numpy as np

from pslam.agent.slam.measurement_model import LikelihoodField, MeasurementConfig, scan_points
from pslam.agent.slam.occupancy_grid import GridConfig, MapStore, integrate_scan_many
from pslam.agent.slam.scan_matching import ScanMatcher
from synthetic import SegmentWorld, loop_route


def _grids(n=5, seed=0):
    """``n`` grids of one store, each mapped from its own noisy copy of the first poses of a loop."""
    rng = np.random.default_rng(seed)
    world = SegmentWorld.box_rooms()
    truth = loop_route(60)
    angles = np.linspace(-np.pi * 3 / 4, np.pi * 3 / 4, 181)
    store = MapStore(GridConfig())
    grids = [store.new_grid() for _ in range(n)]
    for p in truth[:40]:
        r = world.raycast(p, angles, 10.0)
        for g in grids:
            g.integrate_scan(p + rng.normal(0, [0.02, 0.02, 0.01]), r, angles, 10.0)
    return world, truth, angles, grids, rng


def test_match_many_and_log_likelihood_many_equal_one_call_per_grid():
    world, truth, angles, grids, rng = _grids()
    pose = truth[45]
    pts = scan_points(world.raycast(pose, angles, 10.0), angles, 10.0, MeasurementConfig())
    starts = pose + rng.normal(0, [0.1, 0.1, 0.03], (len(grids), 3))
    starts[0] += [1.5, 0.0, 0.4]                       # far off: the grid search runs for this one
    info = np.tile(np.diag([100.0, 100.0, 400.0]), (len(grids), 1, 1))
    matcher = ScanMatcher()
    many = matcher.match_many(grids, starts, pts, starts, info, 0.5)
    assert any(m.searched for m in many) and not all(m.searched for m in many)
    for g, s, i, m in zip(grids, starts, info, many):
        one = matcher.match(g, s, pts, s, i, 0.5)
        assert np.array_equal(one.pose, m.pose) and one.cost == m.cost and one.searched == m.searched
        assert one.good_fraction == m.good_fraction and np.array_equal(one.hessian, m.hessian)
    field = LikelihoodField()
    ll, good = field.log_likelihood_many(grids, starts, pts)
    for g, s, a, b in zip(grids, starts, ll, good):
        assert (a, b) == field.log_likelihood(g, s, pts)
    assert len(set(ll.tolist())) == len(grids)          # the grids and poses differ


def test_integrate_scan_many_equals_one_scan_at_a_time():
    world, truth, angles, grids, rng = _grids(3)
    copies = [g.copy() for g in grids]                 # shared tiles: copy-on-write must hold
    poses = truth[41] + rng.normal(0, 0.02, (3, 3))
    r = world.raycast(truth[41], angles, 10.0)
    integrate_scan_many(grids, poses, r, angles, 10.0)
    for c, p in zip(copies, poses):
        c.integrate_scan(p, r, angles, 10.0)
    for g, c in zip(grids, copies):
        assert np.array_equal(g.log_odds(), c.log_odds()) and np.array_equal(g.likelihood_field(), c.likelihood_field())
