"""The exploration environment: checkers, determinism, the documented reward formula."""
import warnings

import gymnasium as gym
import numpy as np
import pytest

import pslam  # noqa: F401  (registers the environments)


def make(env_id="PSlam/LCorridor-Explore-v0", **config):
    return gym.make(env_id, config={"particles": 5, **config})


@pytest.mark.slow
def test_explore_env_passes_both_checkers():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = make()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped)
        sb3_check(env.unwrapped, warn=True)
    obs, info = env.reset(seed=0)
    assert obs["map"].shape == (4, 64, 64) and obs["map"].dtype == np.uint8
    assert set(info["reward_terms"]) == {"correct", "wrong", "collision", "time"}


def test_seeded_explore_episodes_are_identical():
    def run():
        env = make()
        obs, _ = env.reset(seed=4)
        out = []
        for k in range(25):
            obs, r, term, trunc, info = env.step(np.array([0.6, 0.1 * np.sin(k / 3)], np.float32))
            out.append((obs["map"].copy(), obs["state"].copy(), r, info["pose_estimate"].copy()))
        return out

    for a, b in zip(run(), run()):
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert a[2] == b[2]
        np.testing.assert_array_equal(a[3], b[3])


def _strip(env):
    """The env's scorer on a 1 x 6 strip: truth wall, floor, floor, floor, floor, don't-care."""
    env.reset(seed=0)
    e = env.unwrapped
    truth = np.array([[1, 0, 0, 0, 0, -1]], np.int8)
    e._set_truth(truth, truth == 0)
    e._correct = np.zeros((1, 6), bool)
    e._wrong = np.zeros((1, 6), bool)
    e._first_pred = np.full((1, 6), -1, np.int8)
    e._scored = np.zeros((1, 6), bool)
    return e


def test_reward_formula_on_a_hand_made_case():
    env = make(wrong_weight=2.0, time_penalty=0.01, collision_penalty=1.0)
    e = _strip(env)
    a = e.cell_area
    unknown = np.full((1, 6), -1, np.int8)
    # the agent observes nothing, but predicts the wall and two floor cells correctly, one floor cell wrongly
    predicted = np.array([[1, 0, 0, 1, -1, 0]], np.int8)
    terms, cov = e._score(unknown, predicted, collision=False)
    assert terms["correct"] == pytest.approx(3 * a)          # correct predictions earn without travel
    assert terms["wrong"] == pytest.approx(-2.0 * 1 * a)     # a wrong prediction costs (weight 2)
    assert terms["time"] == -0.01 and terms["collision"] == 0.0
    assert cov[0] == pytest.approx(3 / 4) and cov[1] == 0.0
    assert cov[2] == pytest.approx(2 / 4)                      # the wrong floor cell covers, but not correctly
    # the same map again: nothing new, only the time penalty
    terms, _ = e._score(unknown, predicted, collision=True)
    assert terms["correct"] == 0 and terms["wrong"] == 0 and terms["collision"] == -1.0
    # observation corrects the wrong cell: it becomes correct (reward), no new wrong
    observed = np.array([[-1, -1, -1, 0, -1, -1]], np.int8)
    terms, cov = e._score(observed, predicted, collision=False)
    assert terms["correct"] == pytest.approx(a) and terms["wrong"] == 0
    assert cov[2] == pytest.approx(3 / 4)
    assert e._scored_n == 1 and e._hits == 0                   # the prediction was wrong: a miss


def test_coverage_reward_option_ignores_predictions():
    env = make(reward="coverage")
    e = _strip(env)
    a = e.cell_area
    unknown = np.full((1, 6), -1, np.int8)
    predicted = np.array([[1, 0, 0, 1, -1, 0]], np.int8)     # right and wrong predictions: neither counts
    terms, cov = e._score(unknown, predicted, collision=False)
    assert terms["correct"] == 0 and terms["wrong"] == 0 and cov[1] == 0.0
    observed = np.array([[1, -1, -1, 0, -1, -1]], np.int8)   # two observed cells earn, the wrong one too
    terms, _ = e._score(observed, predicted, collision=False)
    assert terms["correct"] == pytest.approx(2 * a) and terms["wrong"] == 0


@pytest.mark.parametrize("reward", ["prediction", "coverage"])
def test_standing_still_on_the_first_scan_pays_exactly_the_time_penalty(reward):
    """With the agent's map held at the reset scan (its SLAM and predictor stopped), every step of a
    robot standing still earns nothing for area: the first scan was counted at reset, not again."""
    env = make(reward=reward, time_penalty=0.01, wrong_weight=2.0)
    env.reset(seed=0)
    e = env.unwrapped
    observed, _, _ = e.agent.combined()
    assert np.count_nonzero(observed >= 0) > 500         # the first scan is in the map
    e.agent.observe = lambda obs: None                   # and nothing more gets in
    for _ in range(5):
        _, r, terminated, _, info = env.step(np.zeros(2, np.float32))
        assert info["reward_terms"] == {"correct": 0.0, "wrong": 0.0, "collision": 0.0, "time": -0.01}
        assert r == -0.01 and not terminated and not info["collision"]


def test_step_reward_counts_the_cells_new_since_the_last_step():
    """Unfrozen: the correct / wrong terms are the area of the cells that became correct / wrong on
    this step, recomputed here from the agent's maps (the first step does not pay the reset scan)."""
    env = make(wrong_weight=2.0)
    env.reset(seed=0)
    e = env.unwrapped

    def correct_wrong():
        observed, predicted, _ = e.agent.combined()
        state = np.where(observed >= 0, observed, predicted)
        return e.evaluated & (state == e.truth), e.evaluated & (state >= 0) & (state != e.truth)

    c0, w0 = correct_wrong()
    for k in range(12):                                  # a predictor call on step 10
        _, r, _, _, info = env.step(np.zeros(2, np.float32))
        c1, w1 = correct_wrong()
        t = info["reward_terms"]
        assert t["correct"] == e.cell_area * np.count_nonzero(c1 & ~c0)
        assert t["wrong"] == -2.0 * e.cell_area * np.count_nonzero(w1 & ~w0)
        assert r == sum(t.values())
        if k == 0:
            assert t["correct"] < 0.2 * e.cell_area * np.count_nonzero(c0)
        c0, w0 = c1, w1


def test_bad_explore_config():
    with pytest.raises(ValueError, match="config.reward"):
        gym.make("PSlam/LCorridor-Explore-v0", config={"reward": "fun"})
    with pytest.raises(ValueError, match="config.crop_size"):
        gym.make("PSlam/LCorridor-Explore-v0", config={"crop_size": 16})


@pytest.mark.slow
def test_sb3_multi_input_policy_runs_on_the_explore_env():
    from stable_baselines3 import PPO

    env = make(particles=3)
    model = PPO("MultiInputPolicy", env, n_steps=32, batch_size=16, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=32)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))


def test_the_envs_keep_the_predictor_their_figures_were_measured_with():
    """Session 20's wall alignment and right-angle snapping stay off in the exploration envs; a
    user's sub-config overrides merge with the pinned ones key by key."""
    from pslam.agent.prediction.predictor import PredictorConfig
    from pslam.sim.options import dataclass_from
    from pslam.tasks.explore_env import explore_predictor

    pc = dataclass_from(PredictorConfig, explore_predictor({}), "predictor")
    assert pc.ends_fallback and not pc.align_walls and pc.registration.snap_deg == 0.0
    pc = dataclass_from(PredictorConfig, explore_predictor({"registration": {"refine_top": 3}, "align_walls": True}),
                        "predictor")
    assert pc.registration.refine_top == 3 and pc.registration.snap_deg == 0.0 and pc.align_walls
    assert PredictorConfig().align_walls and PredictorConfig().registration.snap_deg == 2.0
