"""Hypotheses never overwrite observed cells; verification retires a wrong one and confirms a right one."""
import numpy as np
import pytest

from pslam.agent.prediction.hypothesis import CONFIRMED, RETIRED, HypothesisLayer, VerificationConfig
from pslam.agent.prediction.registration import RigidTransform

TF = RigidTransform(0.0, 0.0, 0.0)


def _block(r0, r1, c0, c1):
    rr, cc = np.mgrid[r0:r1, c0:c1]
    return rr.ravel(), cc.ravel()


def test_add_never_overwrites_observed_or_claimed_cells():
    tri = np.full((40, 40), -1, np.int8)
    tri[:, :10] = 0                         # observed free
    tri[5, 5] = 1
    layer = HypothesisLayer(tri.shape)
    r, c = _block(0, 20, 0, 20)
    h = layer.add(tri, r, c, np.ones(len(r), np.int8), 0.9, TF, (0, 0, 20, 20), (10, 10))
    assert h is not None
    assert h.n_cells == 20 * 10              # only the unknown half
    assert (layer.state[:, :10] == -1).all()
    view = layer.view(tri)
    np.testing.assert_array_equal(view[:, :10], tri[:, :10])      # observed cells unchanged
    assert (view[:20, 10:20] == 1).all()
    # a second hypothesis over the same cells keeps only the unclaimed ones
    r2, c2 = _block(10, 30, 10, 30)
    h2 = layer.add(tri, r2, c2, np.zeros(len(r2), np.int8), 0.95, TF, (10, 10, 20, 20), (20, 20))
    assert h2.n_cells == 20 * 20 - 10 * 10
    assert (layer.state[10:20, 10:20] == 1).all()
    # cells observed later are shown as observed, whatever was predicted
    tri2 = tri.copy()
    tri2[15, 15] = 0
    assert layer.view(tri2)[15, 15] == 0
    assert not layer.predicted_mask(tri2)[15, 15]


def test_a_hypothesis_that_yields_gives_its_cells_to_one_that_takes_them_and_keeps_the_rest():
    tri = np.full((40, 40), -1, np.int8)
    layer = HypothesisLayer(tri.shape)
    r, c = _block(0, 20, 0, 20)
    cont = layer.add(tri, r, c, np.zeros(len(r), np.int8), 0.0, TF, (0, 0, 20, 20), (10, 10), yields=True)
    plain = layer.add(tri, *_block(0, 20, 20, 30), np.zeros(200, np.int8), 0.9, TF, (0, 20, 20, 10), (25, 10))
    assert layer.yielding_mask()[:20, :20].all() and not layer.yielding_mask()[:20, 20:].any()
    # without take_yielding nothing changes hands
    assert layer.add(tri, *_block(10, 30, 10, 30), np.ones(400, np.int8), 0.9, TF, (10, 10, 20, 20),
                     (20, 20)).n_cells == 400 - 100 - 100
    # with it, the yielding hypothesis's cells change owner; the plain one's do not
    r3, c3 = _block(0, 10, 10, 25)
    reg = layer.add(tri, r3, c3, np.ones(len(r3), np.int8), 0.9, TF, (0, 10, 10, 15), (17, 5),
                    take_yielding=True)
    assert reg.n_cells == 10 * 10                              # columns 10-19 taken, 20-24 kept by plain
    assert (layer.owner[:10, 10:20] == reg.id).all() and (layer.state[:10, 10:20] == 1).all()
    assert (layer.owner[:10, 20:25] == plain.id).all()
    assert (layer.owner[:10, :10] == cont.id).all()             # the rest stays the continuation's
    # retiring the continuation frees only the cells it still owns
    layer.retire(cont)
    assert (layer.owner[:10, 10:20] == reg.id).all() and (layer.state[:10, :10] == -1).all()


def test_too_small_hypothesis_is_dropped():
    tri = np.zeros((10, 10), np.int8)
    tri[0, :5] = -1
    layer = HypothesisLayer(tri.shape, VerificationConfig(min_cells=10))
    r, c = _block(0, 10, 0, 10)
    assert layer.add(tri, r, c, np.zeros(100, np.int8), 0.9, TF, (0, 0, 10, 10), (5, 5)) is None
    assert layer.hypotheses == []


def test_verification_retires_wrong_and_confirms_right():
    shape = (60, 60)
    truth = np.zeros(shape, np.int8)
    truth[30, :] = 1                                   # a wall along row 30
    tri = np.full(shape, -1, np.int8)
    layer = HypothesisLayer(shape)
    r, c = _block(20, 40, 0, 30)
    right = layer.add(tri, r, c, truth[r, c], 0.9, TF, (20, 0, 20, 30), (15, 30))
    r, c = _block(20, 40, 30, 60)
    wrong_states = np.where(r == 25, 1, 0).astype(np.int8)     # wall predicted 5 cells off
    wrong = layer.add(tri, r, c, wrong_states, 0.9, TF, (20, 30, 20, 30), (45, 30))
    assert right is not None and wrong is not None
    # the robot observes the rows 22..38 of everything
    seen = tri.copy()
    seen[22:39] = truth[22:39]
    confirmed, retired = layer.verify(seen, step=7)
    assert wrong.id in retired and wrong.status == RETIRED and wrong.resolved == 7
    assert right.id in confirmed and right.status == CONFIRMED
    assert (layer.state[20:40, 30:60] == -1).all()              # the wrong one left the layer
    assert (layer.owner[20:40, 30:60] == -1).all()
    assert layer.counts() == {"active": 0, "confirmed": 1, "retired": 1}


def test_wall_one_cell_off_is_tolerated():
    shape = (40, 40)
    tri = np.full(shape, -1, np.int8)
    layer = HypothesisLayer(shape, VerificationConfig(tolerance=1))
    r, c = _block(10, 30, 0, 40)
    pred = np.where(r == 20, 1, 0).astype(np.int8)
    h = layer.add(tri, r, c, pred, 0.8, TF, (10, 0, 20, 40), (20, 20))
    seen = np.zeros(shape, np.int8)
    seen[21, :] = 1                                              # the wall is one row higher
    layer.verify(seen)
    assert h.status == CONFIRMED and h.agreement == 1.0


def test_layer_errors():
    layer = HypothesisLayer((5, 5))
    with pytest.raises(ValueError, match="does not match"):
        layer.view(np.zeros((4, 4), np.int8))
    with pytest.raises(ValueError, match="0 \\(free\\) or 1"):
        layer.add(np.full((5, 5), -1, np.int8), [0], [0], [2], 0.5, TF, (0, 0, 1, 1), (0, 0))
    with pytest.raises(ValueError, match="retire_agreement"):
        VerificationConfig(retire_agreement=1.5)


def _wall_ahead(seen_behind: bool):
    """A predicted wall (row 20, cols 5-44) and the floor before it (rows 10-19); the robot's beams
    grazed the wall and freed its row; ``seen_behind``: the space behind it (rows 21-30) seen free too."""
    shape = (40, 50)
    tri = np.full(shape, -1, np.int8)
    rows, cols = np.mgrid[20:21, 5:45]
    layer = HypothesisLayer(shape, VerificationConfig(grazing_guard=True, min_observed=10, min_observed_class=10))
    h = layer.add(tri, rows.ravel(), cols.ravel(), np.ones(rows.size, np.int8), 0.9, TF, (10, 0, 20, 50), (25, 20))
    tri[10:21, 5:45] = 0                       # the face and the wall's own row freed at a grazing angle
    if seen_behind:
        tri[21:31, 5:45] = 0
    return layer, h, tri


def test_grazing_guard_keeps_a_wall_freed_along_its_face_and_retires_one_seen_through():
    layer, h, tri = _wall_ahead(seen_behind=False)
    layer.verify(tri)
    assert h.status == "active" and h.n_observed == 0          # no evidence yet: the space behind is unknown
    plain = HypothesisLayer(tri.shape, VerificationConfig(min_observed=10, min_observed_class=10))
    h_plain = plain.add(np.full(tri.shape, -1, np.int8), h.rows, h.cols, h.states, 0.9, TF, h.window,
                        h.source_centre)
    plain.verify(tri)
    assert h_plain.status == RETIRED                          # without the guard the right wall goes
    layer, h, tri = _wall_ahead(seen_behind=True)
    layer.verify(tri)
    assert h.status == RETIRED                                # seen through: there is no wall
