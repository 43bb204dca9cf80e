"""Corridor continuation: a corridor seen up to a frontier is predicted straight on beyond it."""
import numpy as np
import pytest

from pslam.agent.prediction.corridor import CorridorConfig, continue_corridor, wall_chains
from pslam.agent.prediction.features import extract_lines
from pslam.agent.prediction.frontier import find_frontiers, predictable_unknown
from pslam.agent.prediction.predictor import PredictorConfig, StructurePredictor
from pslam.core.geometry import GridSpec

RES = 0.1


def corridor_seen_to(col_end=60, shape=(60, 130)):
    """A corridor 2 m wide running east (walls on rows 10 and 30), observed from column 5 to
    ``col_end``; unknown beyond."""
    tri = np.full(shape, -1, np.int8)
    tri[11:30, 5:col_end + 1] = 0
    tri[10, 5:col_end + 1] = 1
    tri[30, 5:col_end + 1] = 1
    tri[10:31, 4] = 1                           # the corridor's west end wall
    return tri


def mouth(tri):
    pu = predictable_unknown(tri, 100)
    fr = [f for f in find_frontiers(tri, 5, pu) if f.centroid[1] > 30]
    assert len(fr) == 1
    return fr[0], pu


def cont(tri, fr, pu, **config):
    return continue_corridor(tri, fr.cells, wall_chains(extract_lines(tri == 1)), pu, CorridorConfig(**config), RES)


def test_the_corridor_goes_on_between_its_walls_for_the_configured_length():
    tri = corridor_seen_to()
    fr, pu = mouth(tri)
    rows, cols, states = cont(tri, fr, pu, length_m=4.0)
    assert (states == 0).all()                                # floor only by default
    assert rows.min() >= 11 and rows.max() <= 29              # between the walls, nothing across them
    assert cols.min() == 61 and 99 <= cols.max() <= 101       # 4 m beyond the mouth
    assert (tri[rows, cols] == -1).all()
    # with walls: the two walls go on too, on the walls' rows
    rows, cols, states = cont(tri, fr, pu, length_m=4.0, walls=True)
    assert set(rows[states == 1].tolist()) == {10, 30}


def test_an_observed_wall_across_ends_the_corridor_and_open_space_is_not_a_corridor():
    tri = corridor_seen_to()
    tri[11:30, 80] = 1                                        # an end wall seen 2 m ahead
    fr, pu = mouth(tri)
    _, cols, _ = cont(tri, fr, pu, length_m=4.0)
    assert cols.max() < 80
    # a frontier too wide for a corridor (a hall 5 m across): nothing
    hall = np.full((90, 130), -1, np.int8)
    hall[11:61, 5:61] = 0
    hall[10, 5:61] = 1
    hall[61, 5:61] = 1
    fr, pu = mouth(hall)
    assert cont(hall, fr, pu, length_m=4.0) is None
    # off by default
    tri = corridor_seen_to()
    fr, pu = mouth(tri)
    assert cont(tri, fr, pu) is None


def test_collinear_pieces_of_a_wall_make_one_chain():
    tri = corridor_seen_to()
    tri[10, 20:30] = 0                                        # a door in the north wall
    chains = wall_chains(extract_lines(tri == 1))
    lengths = sorted(c[4] for c in chains)
    north = [c for c in chains if abs(c[0][1] - 10) < 1.5]
    assert len(north) == 1 and north[0][3] - north[0][2] > 50  # one chain across the door
    assert lengths[-1] > 50


def test_the_predictor_continues_a_corridor_registration_cannot_predict():
    tri = corridor_seen_to()
    spec = GridSpec(RES, 0.0, 0.0, tri.shape[1], tri.shape[0])
    plain = StructurePredictor(spec).step(tri, (3.0, 2.0))
    assert not plain.new
    p = StructurePredictor(spec, PredictorConfig(corridor=CorridorConfig(length_m=4.0)))
    res = p.step(tri, (3.0, 2.0))
    assert len(res.new) == 1 and res.new[0].psi == 0.0
    assert any(a.reason == "corridor continued" and a.accepted for a in res.attempts)
    assert (p.layer.state[15, 62:95] == 0).all()
    with pytest.raises(ValueError):
        CorridorConfig(length_m=-1.0)
    with pytest.raises(ValueError):
        CorridorConfig(min_width_m=3.0, max_width_m=2.0)
