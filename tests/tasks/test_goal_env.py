"""The goal-selection environment: checkers, masks, the summed reward, determinism, candidate 0 =
the nearest-frontier goal, the end for want of goals."""
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence

import pslam  # noqa: F401  (registers the environments)
from pslam.agent.navigation.candidates import CANDIDATE_FEATURES
from pslam.agent.navigation.exploration import FrontierExplorer
from pslam.core.geometry import Pose2D
from pslam.sim.world.world import Wall, World
from pslam.tasks.goal_env import END_REASONS, GLOBAL_CHANNELS, GOAL_STATE_FIELDS

ENV_ID = "PSlam/LCorridor-ExploreGoal-v0"


def make(env_id=ENV_ID, explore=None, **config):
    return gym.make(env_id, config={"explore": {"particles": 2, **(explore or {})}, "macro_steps": 20, **config})


def tiny_room():
    """A closed 2 m x 2 m room: the first scans see nearly all of it."""
    wall = Wall(np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float), closed=True)
    return World("tiny", (-0.5, -0.5, 2.5, 2.5), [wall], {"start": Pose2D(0.6, 0.6, 0.0)})


@pytest.mark.slow
def test_goal_env_passes_both_checkers():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    # the checkers step random actions right after resets: with K = 3 every slot holds a goal there
    env = make(candidates=3, macro_steps=5)
    obs, _ = env.reset(seed=123)
    assert env.unwrapped.action_masks().all()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped)
        sb3_check(env.unwrapped, warn=True)


def test_spaces_and_observation_contents():
    env = make()
    obs, info = env.reset(seed=0)
    e = env.unwrapped
    K = e.action_space.n
    assert K == 8 and env.spec.max_episode_steps == 150
    assert obs["map"].shape == (4, 64, 64) and obs["map"].dtype == np.uint8
    assert obs["global_map"].shape == (len(GLOBAL_CHANNELS), 64, 64) and obs["global_map"].dtype == np.uint8
    assert obs["candidates"].shape == (K * len(CANDIDATE_FEATURES),) and obs["state"].shape == (len(GOAL_STATE_FIELDS),)
    assert env.observation_space.contains(obs)
    g = obs["global_map"]
    assert g[0].any() and g[1].any()                   # walls and explored floor
    # the robot's mark: north up, the start (west end of the corridor, south leg) is in the lower left
    rows, cols = np.nonzero(g[3] == 255)
    assert rows.mean() > 32 and cols.mean() < 16
    assert info["candidates"] == len(e.candidates) >= 1


def test_action_masks_match_the_candidates():
    env = make()
    obs, info = env.reset(seed=0)
    e = env.unwrapped
    for _ in range(4):
        n = len(e.candidates)
        mask = e.action_masks()
        assert mask.dtype == bool and mask.tolist() == [i < n for i in range(e.action_space.n)]
        np.testing.assert_array_equal(obs["mask"], mask.astype(np.int8))
        rows = obs["candidates"].reshape(e.action_space.n, len(CANDIDATE_FEATURES))
        for i in range(e.action_space.n):
            if i < n:
                np.testing.assert_array_equal(rows[i], e.candidates[i].features)
            else:
                assert not rows[i].any()
        obs, _, terminated, truncated, info = env.step(n - 1)       # the farthest candidate
        assert info["candidates"] == len(e.candidates)
        if terminated or truncated:
            break


def test_masked_actions_are_refused():
    env = make(candidates=16)
    env.reset(seed=0)
    e = env.unwrapped
    n = len(e.candidates)
    assert n < 16
    with pytest.raises(ValueError, match="masked"):
        env.step(n)
    with pytest.raises(ValueError, match="candidate index"):
        env.step(16)
    # opt-in replacement by candidate 0
    env = make(candidates=16, invalid_action="first")
    env.reset(seed=0)
    _, _, _, _, info = env.step(15)
    assert info["invalid_action"] and info["candidate_index"] == 0


def test_reward_is_the_sum_of_the_sim_step_rewards():
    env = make()
    env.reset(seed=0)
    inner = env.unwrapped.explore
    log = []
    step = inner.step

    def spy(action):
        out = step(action)
        log.append(out)
        return out

    inner.step = spy
    for _ in range(4):
        log.clear()
        _, r, terminated, truncated, info = env.step(0)
        assert info["sim_steps"] == len(log) <= 20
        assert r == pytest.approx(sum(o[1] for o in log), abs=1e-12)
        if log:
            assert info["coverage"] == log[-1][4]["coverage"]
            true = np.array([o[4]["pose"][:2] for o in log])
            assert info["travel_m"] >= np.hypot(*(true[-1] - true[0])) - 1e-9
        assert info["end_reason"] in END_REASONS
        assert set(info["candidate"]) == set(CANDIDATE_FEATURES)
        if terminated or truncated:
            break


def test_seeded_goal_episodes_are_identical():
    def run():
        env = make()
        obs, info = env.reset(seed=3)
        out = [obs]
        for k in range(5):
            n = len(env.unwrapped.candidates)
            obs, r, terminated, truncated, info = env.step(k % n)
            out.append((obs, r, terminated, info["end_reason"], info["sim_steps"], info["pose_estimate"].copy()))
            if terminated or truncated:
                break
        return out

    a, b = run(), run()
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert data_equivalence(x, y, exact=True)


def test_candidate_zero_is_the_nearest_frontier_goal():
    env = make()
    env.reset(seed=0)
    e = env.unwrapped
    for _ in range(4):
        observed, _, spec = e.explore.agent.combined()
        goal = FrontierExplorer(e.explorer_config).choose_goal(observed, spec, e._inner_info["pose_estimate"][:2])
        np.testing.assert_array_equal(e.candidates[0].goal_xy, goal)
        _, _, terminated, truncated, _ = env.step(0)
        if terminated or truncated:
            break


def test_no_candidates_ends_the_episode_at_once():
    # min_frontier above any cluster of the tiny room: nothing to explore from the start
    env = gym.make(ENV_ID, world=tiny_room(),
                   config={"explore": {"particles": 2}, "explorer": {"min_frontier": 10 ** 6}})
    obs, info = env.reset(seed=0)
    assert info["candidates"] == 0 and not obs["mask"].any() and not env.unwrapped.action_masks().any()
    _, r, terminated, truncated, info = env.step(0)
    assert terminated and not truncated and r == 0.0
    assert info["end_reason"] == "no_goals" and info["sim_steps"] == 0


def test_a_fully_known_map_ends_the_episode_with_no_goals():
    env = make(replan_every=5)
    env.reset(seed=0)
    e = env.unwrapped
    assert len(e.candidates) >= 1
    planning_map = e._planning_map

    def known():                                   # the agent's map with nothing unknown left
        observed, spec = planning_map()
        return np.where(observed < 0, 1, observed).astype(np.int8), spec

    e._planning_map = known
    _, _, terminated, truncated, info = env.step(0)
    assert terminated and not truncated
    assert info["end_reason"] == "no_goals" and info["candidates"] == 0
    assert 0 < info["sim_steps"] <= 5                 # the first re-plan found the goal's frontier gone


def test_world_argument_and_registered_ids():
    env = gym.make(ENV_ID, world=tiny_room(), config={"explore": {"particles": 2}})
    assert env.unwrapped.explore.sim.world.name == "tiny"
    for env_id in ("PSlam/Office-ExploreGoal-v0", "PSlam/LCorridor-ExploreGoal-v0",
                   "PSlam/RandomOffice-ExploreGoal-v0"):
        assert gym.spec(env_id).max_episode_steps == 150


def test_bad_goal_config():
    with pytest.raises(ValueError, match="config.candidates"):
        make(candidates=0)
    with pytest.raises(ValueError, match="config.explorer.fun"):
        make(explorer={"fun": 1})
    with pytest.raises(ValueError, match="config.invalid_action"):
        make(invalid_action="ignore")
    with pytest.raises(ValueError, match="config.reward"):
        make(explore={"reward": "fun"})


@pytest.mark.slow
def test_maskable_ppo_runs_on_the_goal_env():
    sb3_contrib = pytest.importorskip("sb3_contrib")

    env = make()
    model = sb3_contrib.MaskablePPO("MultiInputPolicy", env, n_steps=16, batch_size=8, n_epochs=1, seed=0,
                                    device="cpu")
    model.learn(total_timesteps=16)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, action_masks=env.unwrapped.action_masks(), deterministic=True)
    assert env.unwrapped.action_masks()[int(action)]
