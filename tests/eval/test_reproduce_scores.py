"""The scores of the office experiment's barred wing (pslam.eval.reproduce.unreachable_scores)."""
import numpy as np
import pytest

from pslam.eval.reproduce import unreachable_scores


def _building():
    """A 20 x 30 raster: outside (-1) around a building whose west half (cols 2-13) is reachable
    floor and whose east room (cols 15-26, rows 3-16) is unreachable, behind a wall at col 14;
    the room's outer walls at rows 2 / 17 and col 27."""
    truth = np.full((20, 30), -1, np.int8)
    truth[2:18, 1:28] = 1
    truth[3:17, 2:14] = 0
    truth[3:17, 15:27] = 0
    reachable = np.zeros_like(truth, bool)
    reachable[3:17, 2:14] = True
    observed = np.where(reachable | (truth == 1) & (np.arange(30) <= 14), truth, -1).astype(np.int8)
    return truth, reachable, observed


def test_a_right_prediction_scores_one_and_a_flood_does_not():
    truth, reachable, observed = _building()
    right = np.where(observed < 0, truth, -1).astype(np.int8)       # the room and its walls as they are
    s = unreachable_scores(truth, reachable, observed, right, 0.01)
    assert s["unreachable_floor_m2"] == pytest.approx(12 * 14 * 0.01)
    assert s["unreachable_floor_predicted_m2"] == pytest.approx(12 * 14 * 0.01)
    assert s["unreachable_prediction_accuracy"] == s["unreachable_prediction_precision"] == 1.0
    assert s["unreachable_walls_predicted_m2"] > 0 and s["predicted_outside_m2"] == 0.0
    # a flood of floor through the room's unseen outer walls and out of the building
    flood = np.where(observed < 0, 0, -1).astype(np.int8)
    f = unreachable_scores(truth, reachable, observed, flood, 0.01)
    assert f["unreachable_prediction_accuracy"] == 1.0                  # floor cells alone cannot tell
    walls = 13 * 2 + 14                                                # rows 2 / 17 (cols 15-27), col 27
    assert f["unreachable_prediction_precision"] == pytest.approx(12 * 14 / (12 * 14 + walls), abs=1e-4)
    assert f["predicted_outside_m2"] > 0


def test_nothing_predicted_reads_none():
    truth, reachable, observed = _building()
    s = unreachable_scores(truth, reachable, observed, np.full_like(truth, -1), 0.01)
    assert s["unreachable_floor_predicted_m2"] == 0.0
    assert s["unreachable_prediction_accuracy"] is None and s["unreachable_prediction_precision"] is None


def test_outer_walls_observed_and_the_floor_within_the_observed_extent():
    truth, reachable, observed = _building()
    s = unreachable_scores(truth, reachable, observed, np.full_like(truth, -1), 0.01)
    # the room's outer walls (rows 2 / 17 east of col 14, col 27): only their west ends, cols 13-14
    # of rows 2 / 17, lie within two cells of the room's floor and were observed
    assert 0.0 < s["unreachable_outer_walls_observed"] < 0.2
    assert s["unreachable_floor_in_extent_m2"] == 0.0        # the observed cells end at col 14
    seen = observed.copy()
    seen[10, 20] = 0                                          # one cell glimpsed inside the room
    right = np.where(seen < 0, truth, -1).astype(np.int8)
    e = unreachable_scores(truth, reachable, seen, right, 0.01)
    assert e["unreachable_floor_in_extent_m2"] == pytest.approx(6 * 14 * 0.01)      # cols 15-20
    assert e["unreachable_floor_in_extent_unseen_m2"] == pytest.approx((6 * 14 - 1) * 0.01)
    assert e["unreachable_floor_in_extent_predicted_m2"] == pytest.approx((6 * 14 - 1) * 0.01)
    assert e["unreachable_in_extent_precision"] == 1.0
