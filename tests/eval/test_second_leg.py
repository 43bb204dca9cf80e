"""The L-corridor's second leg is predicted before the corner with corridor continuation, not without."""
import pytest

from pslam.eval.prediction_runs import simulate_run
from pslam.eval.second_leg import second_leg_at_corner


@pytest.fixture(scope="module")
def run():
    return simulate_run("l_corridor")


def test_corridor_continuation_predicts_half_of_leg_two_before_the_corner(run):
    r = second_leg_at_corner(run, 6.0)
    assert 18.0 <= r["x_m"] < 18.2                 # stopped at the corner square
    assert r["predicted_share"] >= 0.5 and r["right_share"] >= 0.9
    none = second_leg_at_corner(run, 0.0)           # registration alone: nothing there
    assert none["predicted_share"] == 0.0 and none["hypotheses"] == 0
