"""P-SLAM's S2 term: the hypotheses' sensor model and its place in the particle weights."""
import gymnasium as gym
import numpy as np
import pytest

import pslam  # noqa: F401  (registers the environments)
from pslam.agent.prediction.structure_likelihood import HypothesisMeasurementModel, S2Config
from pslam.core.geometry import GridSpec


def test_s2_prefers_poses_that_put_endpoints_on_predicted_walls():
    spec = GridSpec(0.1, 0.0, 0.0, 40, 40)
    predicted = np.full((40, 40), -1, np.int8)
    predicted[10:30, 10:30] = 0
    predicted[10:30, 30] = 1                         # a predicted wall at x = 3.05 m
    observed = np.full((40, 40), -1, np.int8)        # nothing observed there yet
    model = HypothesisMeasurementModel(S2Config(sigma=0.1))
    model.update(predicted, observed, spec)
    pts = np.stack([np.full(9, 1.05), np.linspace(-0.4, 0.4, 9)], -1)   # a wall 1.05 m ahead
    poses = np.array([[2.0, 2.0, 0.0], [1.7, 2.0, 0.0], [2.0, 2.0, 0.15]])
    ll, used = model.log_likelihood(poses, pts)
    assert (used == 9).all()
    assert ll[0] > ll[1] + 5 and ll[0] > ll[2] + 0.5   # the true pose explains the predicted wall best
    # observed cells are S1's business: no S2 term there
    model.update(predicted, np.zeros((40, 40), np.int8), spec)
    ll, used = model.log_likelihood(poses, pts)
    assert (used == 0).all() and (ll == 0).all()


def _estimates(**config):
    env = gym.make("PSlam/Office-Explore-v0", config={"particles": 8, "predict_every": 5, **config})
    obs, info = env.reset(seed=3)
    route = env.unwrapped.sim.world.routes["tour"]
    from pslam.sim.drivers import WaypointFollower

    drv = WaypointFollower(route, robot=env.unwrapped.sim.robot_params)
    est, hyps = [], 0
    for _ in range(400):
        obs, r, term, trunc, info = env.step(drv(None, info))
        est.append(info["pose_estimate"].copy())
        hyps = sum(info["hypotheses"].values())
    return np.array(est), hyps


@pytest.mark.slow
def test_s2_weight_zero_reproduces_plain_rbpf_exactly():
    plain, _ = _estimates(prediction=False)
    zero, hyps = _estimates(s2_weight=0.0)
    np.testing.assert_array_equal(plain, zero)       # bit for bit: the predictor draws no random numbers
    assert hyps > 0                                  # ... although it made hypotheses
    with_s2, _ = _estimates(s2_weight=1.0)
    assert not np.array_equal(plain, with_s2)        # S2 on changes the weights
