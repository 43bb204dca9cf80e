"""The building outline: unobserved gaps between collinear wall pieces are walls to the predictor."""
import numpy as np

from pslam.agent.prediction.features import extract_lines
from pslam.agent.prediction.hypothesis import HypothesisLayer
from pslam.agent.prediction.outline import gap_barriers
from pslam.agent.prediction.registration import RigidTransform


def outer_wall_with_a_gap(gap_rows=(30, 50)):
    """A vertical outer wall at column 20 seen in two pieces (rows 5-29 and 51-75), free floor east of
    it, unknown west of it and in the gap."""
    tri = np.full((80, 60), -1, np.int8)
    tri[5:76, 21:50] = 0
    tri[5:76, 20] = 1
    tri[gap_rows[0]:gap_rows[1] + 1, 20] = -1
    return tri


def test_the_gap_between_two_pieces_of_one_wall_is_a_barrier():
    tri = outer_wall_with_a_gap()
    b = gap_barriers(tri, extract_lines(tri == 1), min_wall=10, max_gap=30)
    rows, cols = np.nonzero(b)
    assert set(cols.tolist()) == {20} and rows.min() <= 31 and rows.max() >= 49   # the whole gap, nothing else
    assert not (b & (tri == 1)).any()
    # a gap wider than max_gap stays open; so does one someone looked through
    assert not gap_barriers(tri, extract_lines(tri == 1), min_wall=10, max_gap=15).any()
    seen = tri.copy()
    seen[38:42, 10:21] = 0                                      # floor observed on both sides of the gap
    assert not gap_barriers(seen, extract_lines(seen == 1), min_wall=10, max_gap=30).any()
    # a free gap cell seen from one side only (the robot's footprint) does not open it
    foot = tri.copy()
    foot[38:42, 20] = 0
    assert gap_barriers(foot, extract_lines(foot == 1), min_wall=10, max_gap=30)[38:42, 20].all()


def test_a_short_stub_counts_with_the_long_wall_and_crossing_walls_make_no_gap():
    tri = outer_wall_with_a_gap()
    tri[38:45, 20] = 1                                          # a 0.7 m stub seen in the gap
    b = gap_barriers(tri, extract_lines(tri == 1), min_wall=10, max_gap=30)
    assert b[31:38, 20].all() and b[46:50, 20].all()
    cross = np.full((80, 60), -1, np.int8)
    cross[10:70, 10:50] = 0
    cross[40, 10:50] = 1                                        # perpendicular walls, not collinear
    cross[10:35, 30] = 1
    assert not gap_barriers(cross, extract_lines(cross == 1), min_wall=10, max_gap=30).any()


def test_predictions_beyond_the_outline_are_pruned_and_a_predicted_wall_in_the_gap_is_kept():
    tri = outer_wall_with_a_gap()
    layer = HypothesisLayer(tri.shape)
    rr, cc = np.mgrid[32:49, 5:26]                              # floor through the gap, out of the building
    states = np.zeros(rr.shape, np.int8)
    states[:, 20 - 5] = 1                                       # with the gap's own wall predicted
    layer.add(tri, rr.ravel(), cc.ravel(), states.ravel(), 0.9, RigidTransform(0.0, 0.0, 0.0), (30, 0, 20, 30),
              (15.0, 40.0))
    assert (layer.state[32:49, 5:20] == 0).all()
    b = gap_barriers(tri, extract_lines(tri == 1), min_wall=10, max_gap=30)
    dropped = layer.prune_beyond(tri, b, wall_cells=2)
    assert dropped == 17 * 15
    assert (layer.state[32:49, 5:20] < 0).all()                 # outside: gone
    assert (layer.state[32:49, 20] == 1).all()                  # the gap's wall: kept


def test_gap_walls_predict_the_gap_as_wall_and_it_is_confirmed_when_seen():
    from pslam.agent.prediction.predictor import PredictorConfig, StructurePredictor
    from pslam.core.geometry import GridSpec

    tri = outer_wall_with_a_gap()                               # a 2 m gap (rows 30-50) at 0.1 m cells
    spec = GridSpec(0.1, 0.0, 0.0, tri.shape[1], tri.shape[0])
    off = StructurePredictor(spec, PredictorConfig(psi_threshold=1.0))
    assert not off.step(tri).new                                # off by default
    pred = StructurePredictor(spec, PredictorConfig(psi_threshold=1.0, gap_walls_m=3.0))
    res = pred.step(tri)
    assert len(res.new) == 1
    h = res.new[0]
    assert set(h.cols.tolist()) == {20} and (h.states == 1).all() and 19 <= h.n_cells <= 21
    assert pred.attempted[31:50, 20].all()
    assert not StructurePredictor(spec, PredictorConfig(psi_threshold=1.0, gap_walls_m=1.5)).step(tri).new   # too wide
    again = pred.step(tri)                                      # the next call: the gap is held, not added twice
    assert not again.new and not again.retired and pred.layer.state[31:50, 20].tolist() == [1] * 19
    # lines are looked for around the robot (gap_walls_window_m); the whole map without a position
    near = StructurePredictor(spec, PredictorConfig(psi_threshold=1.0, gap_walls_m=3.0, gap_walls_window_m=6.0))
    assert len(near.step(tri, robot_xy=(3.5, 4.0)).new) == 1
    far = StructurePredictor(spec, PredictorConfig(psi_threshold=1.0, gap_walls_m=3.0, gap_walls_window_m=6.0))
    assert not far.step(tri, robot_xy=(40.0, 40.0)).new
    # a gap whose floor was seen through is no wall
    through = tri.copy()
    through[38:42, 10:21] = 0
    assert not StructurePredictor(spec, PredictorConfig(psi_threshold=1.0, gap_walls_m=3.0)).step(through).new
