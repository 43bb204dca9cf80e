"""Loop-closure refinement: surfel normals face the sensor, the ICP recovers a known relative pose
well below the matcher's 0.05 m lattice, its information is loose along a corridor (in the pose
graph's error frame), a start far from the answer is refused, and a loop edge leaves from the
submap node nearest to the query."""
import math

import numpy as np

from pslam.agent.slam.loop_closure import LoopClosureConfig, build_submap, gather_surfels, match
from pslam.agent.slam.scan_refinement import RefineConfig, beam_surfels, refine
from pslam.core.geometry import relative_pose
from synthetic import SegmentWorld

ANGLES = np.linspace(-np.pi / 2, np.pi / 2, 181)


def _scan(world, pose, rng, max_range=30.0):
    r = world.raycast(pose, ANGLES, max_range)
    ok = r < max_range
    r = r + rng.normal(0.0, 0.01, r.shape)
    pts = np.stack([r[ok] * np.cos(ANGLES[ok]), r[ok] * np.sin(ANGLES[ok])], 1)
    return pts, beam_surfels(r, ANGLES, ok, RefineConfig())


def _submap_and_query(world, poses, query, seed=0):
    rng = np.random.default_rng(seed)
    config = LoopClosureConfig()
    scans = [_scan(world, p, rng) for p in poses]
    sm = build_submap(0, len(poses) - 1, poses, [s[0] for s in scans], config, [s[1] for s in scans])
    q_pts, q_surf = _scan(world, query, rng)
    return sm, q_pts, gather_surfels(np.zeros((1, 3)), [q_surf], config.resolution), config


def _box_rooms_case():
    """A submap of 11 scans along a turn in the box-rooms world and a query from another pose."""
    world = SegmentWorld.box_rooms()
    poses = np.array([[2.0 + 0.3 * k, 4.0, 0.6 * k] for k in range(11)])
    query = np.array([3.5, 3.0, 0.4])
    return _submap_and_query(world, poses, query), relative_pose(poses[0], query)


def test_surfel_normals_face_the_sensor_and_the_wall():
    world = SegmentWorld([(3.0, -5.0, 3.0, 5.0)])              # a wall 3 m ahead, across the view
    r = world.raycast((0.0, 0.0, 0.0), ANGLES, 30.0)
    ok = r < 30.0
    pts, nrm = beam_surfels(r, ANGLES, ok, RefineConfig())
    assert len(pts) > 100
    np.testing.assert_allclose(nrm, np.tile([-1.0, 0.0], (len(nrm), 1)), atol=1e-6)
    # the beams past the wall's ends have no neighbours on it: no surfel there
    assert np.all(np.abs(pts[:, 1]) <= 5.0)


def test_refinement_recovers_a_known_pose_below_the_lattice():
    (sm, q_pts, (qp, qn), config), truth = _box_rooms_case()
    r = match(sm, q_pts, truth + np.array([0.4, -0.3, 0.04]), 1.0, 0.1, config)
    assert r.accepted
    lattice = np.hypot(*(r.pose[:2] - truth[:2]))
    out = refine(sm.surfels, qp, qn, r.pose, RefineConfig())
    assert out.reason == "ok"
    err = np.hypot(*(out.pose[:2] - truth[:2]))
    assert err < 0.005, (err, lattice)
    assert abs(out.pose[2] - truth[2]) < math.radians(0.05)


def test_information_is_loose_along_a_corridor_in_the_query_frame():
    world = SegmentWorld([(-20.0, 0.0, 20.0, 0.0), (-20.0, 2.0, 20.0, 2.0)])   # a featureless corridor along x
    poses = np.array([[-3.0 + 0.5 * k, 1.0, 0.0] for k in range(13)])
    query = np.array([0.5, 1.2, math.pi / 2])        # facing across the corridor's axis
    sm, _, (qp, qn), _ = _submap_and_query(world, poses, query)
    truth = relative_pose(poses[0], query)
    out = refine(sm.surfels, qp, qn, truth + np.array([0.0, 0.02, 0.002]), RefineConfig())
    assert out.reason == "ok"
    assert abs(out.pose[1] - truth[1]) < 0.005          # across the corridor: pinned down
    info = out.information(RefineConfig(), np.zeros((3, 3)))
    w, v = np.linalg.eigh(info[:2, :2])
    # the corridor's axis (world x) is the query frame's -y: the weak direction there
    assert abs(v[1, 0]) > 0.99, v
    assert w[1] > 20 * w[0]


def test_a_start_far_off_is_refused():
    (sm, _, (qp, qn), _), truth = _box_rooms_case()
    out = refine(sm.surfels, qp, qn, truth + np.array([0.5, 0.0, 0.0]), RefineConfig(max_pair_m=0.6))
    assert out.pose is None and out.reason == "left the cell"


def test_loop_edge_is_anchored_at_the_nearest_submap_node():
    from pslam.agent.slam.graph_backend import GraphBackend
    from pslam.agent.slam.loop_closure import Submap
    from pslam.agent.slam.pose_graph import LOOP

    gb = GraphBackend()
    for k in range(30):
        gb.graph.add_node([0.1 * k, 0.0, 0.0])
    gb.travel = [0.1 * k for k in range(30)]
    rel = np.array([[0.5 * k, 0.0, 0.02 * k] for k in range(8)])          # nodes 10..17 in node 10's frame
    sm = Submap(10, 17, np.zeros((1, 2)), rel, np.zeros(2), 1.0)
    z = np.array([2.1, 0.3, 0.5])                                          # the query in node 10's frame
    info = np.diag([1.0, 2.0, 3.0])
    gb._add_loop(29, sm, z, info)
    i, j, Z, Om, kind = gb.graph._arrays()
    assert kind[-1] == LOOP and (i[-1], j[-1]) == (14, 29)                # node 14 sits at x = 2.0
    np.testing.assert_allclose(Z[-1], relative_pose(rel[4], z))
    np.testing.assert_array_equal(Om[-1], info)
