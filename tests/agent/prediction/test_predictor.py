"""The predictor on synthetic maps: a repeated room is predicted, a unique one is not."""

import numpy as np
import pytest

from pslam.agent.prediction.frontier import find_frontiers, frontier_mask, predictable_unknown, select_targets
from pslam.agent.prediction.predictor import PredictorConfig, StructurePredictor
from pslam.core.geometry import GridSpec
from pslam.core.tristate import downsample_tristate
from synthetic import room_row, visible_cells, wall_raster

RES = 0.1

_raster, _visible, _room_row = wall_raster, visible_cells, room_row




def _scenario(widths, shape=(110, 220)):
    walls, x_end = _room_row(widths)
    occ = _raster(walls, shape)
    truth = np.where(occ, 1, 0).astype(np.int8)
    # the robot went along the corridor and through the first rooms; the last room only seen from
    # the corridor in front of its door
    xs = np.cumsum([1.0] + list(widths))
    vps = [(x, 8.0) for x in np.arange(1.6, xs[-2] - 1.0, 0.5)]
    for k in range(len(widths) - 1):
        vps += [(xs[k] + 0.85, 6.2), (xs[k] + widths[k] / 2, 4.5), (xs[k] + widths[k] - 0.8, 3.0)]
    seen = _visible(occ, vps)
    tri = np.where(seen, truth, -1).astype(np.int8)
    return tri, truth, xs


def _run(tri, config=None, calls=3):
    spec = GridSpec(RES, 0.0, 0.0, tri.shape[1], tri.shape[0])
    p = StructurePredictor(spec, config or PredictorConfig(max_targets=6))
    for k in range(calls):
        p.step(tri, None, k)
    return p


def test_repeated_room_is_predicted_with_high_hit_rate():
    tri, truth, xs = _scenario([4.0, 4.0, 4.0, 4.0])
    p = _run(tri)
    pred = p.layer.predicted_mask(tri)
    # the unseen part of the last room
    last = np.zeros(tri.shape, bool)
    c0, c1 = int(xs[-2] / RES) + 1, int(xs[-1] / RES)
    last[21:70, c0:c1] = True
    unseen = last & (tri < 0)
    assert unseen.sum() > 500
    covered = (pred & unseen).sum() / unseen.sum()
    assert covered > 0.7, covered
    st = p.layer.state
    acc = (st[pred] == truth[pred]).mean()
    occ_prec = (truth[pred & (st == 1)] == 1).mean()
    assert acc > 0.97, acc
    assert occ_prec > 0.85, occ_prec
    # nothing was written into observed cells
    assert (p.view(tri)[tri >= 0] == tri[tri >= 0]).all()
    assert all(h.psi >= p.config.psi_threshold for h in p.hypotheses)


def test_no_repetition_gives_no_accepted_hypothesis():
    # one visited room and one, of another shape, seen through its door: nothing to copy from
    walls = [((1, 2), (5, 2)), ((1, 2), (1, 7)), ((5, 2), (5, 7)), ((1, 7), (1.4, 7)), ((2.3, 7), (5, 7)),
             # second room: 7 m wide, 3 m deep, slanted back wall, door in the middle
             ((5, 7), (8, 7)), ((9, 7), (12, 7)), ((5, 4), (12, 3.0)), ((12, 3.0), (12, 7)),
             ((1, 9), (12, 9)), ((1, 7), (1, 9)), ((12, 7), (12, 9))]
    occ = _raster(walls, (110, 140))
    truth = np.where(occ, 1, 0).astype(np.int8)
    vps = [(x, 8.0) for x in np.arange(1.6, 11.5, 0.5)] + [(1.85, 6.2), (3.0, 4.5), (4.2, 3.0)]
    tri = np.where(_visible(occ, vps), truth, -1).astype(np.int8)
    p = _run(tri)
    # at the default threshold nothing is accepted: the best match (a generic wall-and-corner
    # continuation, Ψ ≈ 0.66) is rejected
    assert p.hypotheses == []
    assert any(a.reason == "psi below threshold" for a in p.attempts)
    # with a permissive threshold at most a sliver (< 2 m²) is predicted, and it is right
    p = _run(tri, PredictorConfig(max_targets=6, psi_threshold=0.5))
    st = p.layer.state
    pred = p.layer.predicted_mask(tri)
    assert pred.sum() * RES ** 2 < 2.0, pred.sum()
    if pred.any():
        assert (st[pred] == truth[pred]).mean() > 0.9
    assert all(h.n_cells * RES ** 2 < 2.0 for h in p.hypotheses)


def test_frontiers_and_targets():
    tri = np.full((40, 60), -1, np.int8)
    tri[5:35, 5:30] = 0
    tri[5:35, 30] = 1
    tri[18:22, 30] = 0                       # an opening in the wall -> a frontier there
    tri[2, 2] = 0                            # isolated speckle known free
    pu = predictable_unknown(tri, min_area=20)
    fm = frontier_mask(tri, pu)
    assert fm[19, 30] and not fm[19, 10]
    fr = find_frontiers(tri, min_size=3, predictable=pu)
    assert len(fr) >= 1
    big = fr[0]
    assert big.size >= 25
    t = select_targets(fr, 1, "nearest", robot_rc=(20, 31))
    assert len(t) == 1
    with pytest.raises(ValueError, match="needs the robot"):
        select_targets(fr, 1, "nearest")
    with pytest.raises(ValueError, match="strategy"):
        select_targets(fr, 1, "random")


def test_downsample_tristate():
    fine = np.array([[1, 0, -1, -1],
                     [0, 0, -1, 0],
                     [-1, -1, 0, 0],
                     [-1, -1, 0, 1]], np.int8)
    spec = GridSpec(0.05, 1.0, 2.0, 4, 4)
    coarse, cs = downsample_tristate(fine, 2, spec)
    np.testing.assert_array_equal(coarse, [[1, 0], [-1, 1]])
    assert cs == GridSpec(0.1, 1.0, 2.0, 2, 2)
    c2, cs2 = downsample_tristate(fine, 2, spec, offset=(1, 1))
    assert c2.shape == (1, 1) and c2[0, 0] == 0 and cs2.origin_x == pytest.approx(1.05)
    with pytest.raises(ValueError, match="factor"):
        downsample_tristate(fine, 0)


def test_predictor_input_errors():
    spec = GridSpec(RES, 0.0, 0.0, 20, 10)
    p = StructurePredictor(spec)
    with pytest.raises(ValueError, match="does not match"):
        p.step(np.zeros((5, 5), np.int8))
    with pytest.raises(ValueError, match="tri-state"):
        p.step(np.zeros((10, 20), float))
    with pytest.raises(ValueError, match="psi_threshold"):
        PredictorConfig(psi_threshold=1.5)


def _first_two_rooms_mapped(n_rooms, corridor_vps, max_range, cols):
    """A row of ``n_rooms`` equal 4 m rooms: the corridor seen from ``corridor_vps`` and the first
    two rooms visited. Returns (tri, truth, room edges x in metres)."""
    widths = [4.0] * n_rooms
    walls, _ = _room_row(widths)
    occ = _raster(walls, (110, cols))
    truth = np.where(occ, 1, 0).astype(np.int8)
    xs = np.cumsum([1.0] + widths)
    vps = list(corridor_vps)
    for k in range(2):
        vps += [(xs[k] + 0.85, 6.2), (xs[k] + 2.0, 4.5), (xs[k] + 3.2, 3.0)]
    return np.where(_visible(occ, vps, max_range=max_range), truth, -1).astype(np.int8), truth, xs


def test_chained_predictions_extend_beyond_the_first():
    # seven equal rooms; the robot saw the first two and 6 m of corridor: without chaining only the
    # space next to the observed frontier is predicted, with chaining hypotheses extend hypotheses
    # further east, and stay right
    tri, truth, _ = _first_two_rooms_mapped(7, [(x, 8.0) for x in np.arange(1.6, 9.0, 0.5)], 6.0, 320)
    x_seen = np.nonzero(tri >= 0)[1].max()
    out = {}
    for chain in (False, True):
        p = _run(tri, PredictorConfig(max_targets=6, chain=chain), calls=8)
        pred = p.layer.predicted_mask(tri)
        st = p.layer.state
        assert pred.any() and (st[pred] == truth[pred]).mean() > 0.95
        assert (p.view(tri)[tri >= 0] == tri[tri >= 0]).all()      # observed cells untouched
        out[chain] = (pred.sum(), np.nonzero(pred)[1].max())
    assert out[True][0] > 2 * out[False][0], out
    assert out[True][1] > x_seen + 20 > out[False][1], (out, x_seen)


def test_wall_ends_fallback_predicts_rooms_seen_only_through_their_doors():
    # six equal rooms; the robot mapped the first two and looked along the corridor: the rooms
    # ahead show only door gaps in a straight wall (no corner in their windows), so only wall-end
    # (door jamb) control points can register them
    corridor = [(x, 8.0) for x in np.arange(1.6, 8.5, 0.5)] + [(x, 8.7) for x in np.arange(8.5, 12.0, 0.5)]
    tri, truth, xs = _first_two_rooms_mapped(6, corridor, 30.0, 280)
    ahead = np.zeros(tri.shape, bool)
    ahead[21:70, int(xs[3] / RES):int(xs[-1] / RES)] = True
    assert ((tri < 0) & ahead).sum() > 5000
    got = {}
    for fallback in (False, True):
        p = _run(tri, PredictorConfig(max_targets=6, ends_fallback=fallback), calls=6)
        pred = p.layer.predicted_mask(tri) & ahead
        got[fallback] = pred.sum()
        if pred.any():
            assert (p.layer.state[pred] == truth[pred]).mean() > 0.95
    assert got[False] < 100 and got[True] > 1000, got
