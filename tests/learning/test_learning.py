"""pslam.learning: a tiny training run saves, loads and resumes; evaluation tables; learning curves."""
import json

import numpy as np
import pytest

pytest.importorskip("sb3_contrib")

from pslam.learning.curves import learning_curve, read_monitor, write_learning_curve  # noqa: E402
from pslam.learning.evaluation import EvalSettings, evaluate, evaluation_table, policy_episode  # noqa: E402
from pslam.learning.training import TrainConfig, train  # noqa: E402

TINY = dict(env_id="PSlam/LCorridor-ExploreGoal-v0", n_envs=1, n_steps=16, batch_size=16, n_epochs=1,
            checkpoint_every=16, max_episode_steps=20,
            env_config={"explore": {"slam": "oracle", "particles": 1}, "candidates": 4})


@pytest.mark.slow
def test_tiny_training_saves_loads_and_resumes(tmp_path):
    from sb3_contrib import MaskablePPO

    out = tmp_path / "run"
    r1 = train(TrainConfig(total_timesteps=32, **TINY), out, progress=False)
    assert r1.timesteps == 32 and r1.resumed_from is None
    assert (out / "policy.zip").is_file() and (out / "checkpoints" / "step_32.rng").is_file()
    with pytest.raises(ValueError, match="--resume"):
        train(TrainConfig(total_timesteps=48, **TINY), out, progress=False)
    with pytest.raises(ValueError, match="another config"):
        train(TrainConfig(total_timesteps=48, **{**TINY, "n_steps": 8}), out, resume=True, progress=False)
    r2 = train(TrainConfig(total_timesteps=48, **TINY), out, resume=True, progress=False)
    assert r2.resumed_from == 32 and r2.timesteps == 48          # the step counter continues
    log = json.loads((out / "train.json").read_text())
    assert [s["timesteps"] for s in log["sessions"]] == [32, 48]
    model = MaskablePPO.load(out / "policy.zip")
    assert model.num_timesteps == 48
    png = write_learning_curve(out)
    assert png.is_file() and json.loads(png.with_suffix(".json").read_text())["window"] == 20


def test_low_level_env_trains_with_plain_ppo_and_resumes(tmp_path):
    """A (v, ω) env: PPO (no masks), SB3's multi-input policy, the same run folder and resume."""
    from stable_baselines3 import PPO

    cfg = dict(env_id="PSlam/LCorridor-Explore-v0", n_envs=1, n_steps=16, batch_size=16, n_epochs=1,
               checkpoint_every=16, max_episode_steps=30, policy="multi-input",
               env_config={"slam": "oracle", "prediction": False})
    out = tmp_path / "ppo"
    r1 = train(TrainConfig(total_timesteps=16, **cfg), out, progress=False)
    r2 = train(TrainConfig(total_timesteps=32, **cfg), out, resume=True, progress=False)
    assert (r1.timesteps, r2.resumed_from, r2.timesteps) == (16, 16, 32)
    # the checkpoints stay on the --checkpoint-every grid after the resume (none at step 17)
    assert sorted(p.name for p in (out / "checkpoints").glob("step_*.rng")) == ["step_16.rng", "step_32.rng"]
    model = PPO.load(out / "policy.zip")
    assert model.num_timesteps == 32 and model.action_space.shape == (2,)
    with pytest.raises(ValueError, match="multi-input"):
        TrainConfig(env_id="PSlam/LCorridor-Explore-v0")               # the candidate scorer is for goals
    with pytest.raises(ValueError, match="not an exploration environment"):
        TrainConfig(env_id="PSlam/Office-v0", policy="multi-input")


def test_learning_curve_is_a_running_mean(tmp_path):
    (tmp_path / "rank_0.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n1.0,10,0.5\n3.0,10,1.0\n')
    (tmp_path / "rank_1.monitor.csv").write_text('#{"t_start": 0}\nr,l,t\n5.0,20,0.7\n9.0,5\n')  # cut short
    eps = read_monitor(tmp_path)
    assert eps.tolist() == [[0.5, 10, 1.0], [0.7, 20, 5.0], [1.0, 10, 3.0]]
    x, y = learning_curve(eps, window=2)
    assert x.tolist() == [10, 30, 40] and y.tolist() == [1.0, 3.0, 4.0]


def test_evaluation_is_seeded_and_tabulated():
    settings = EvalSettings(particles=1, max_sim_steps=30)
    a = evaluate(None, ["l_corridor"], [0], settings, explorers=("frontier", "goal-0"), progress=False)
    b = evaluate(None, ["l_corridor"], [0], settings, explorers=("frontier", "goal-0"), progress=False)
    strip = [{k: v for k, v in m.items() if k != "seconds"} for n in ("frontier", "goal-0") for m in a["l_corridor"][n]]
    again = [{k: v for k, v in m.items() if k != "seconds"} for n in ("frontier", "goal-0") for m in b["l_corridor"][n]]
    assert strip == again
    assert a["l_corridor"]["frontier"][0]["steps"] == 30
    md = evaluation_table(a)
    assert md[0] == "| worlds | metric | frontier | goal-0 |"
    assert any("collision steps" in line for line in md)
    with pytest.raises(ValueError, match="unknown explorer"):
        evaluate(None, ["l_corridor"], [0], settings, explorers=("nope",), progress=False)


@pytest.mark.slow
def test_candidate_zero_every_step_is_the_nearest_frontier_explorer():
    """With macro_steps = replan_every (the default), always choosing candidate 0 drives the same
    episode as the nearest-frontier explorer, step for step."""
    import gymnasium as gym

    from pslam.eval.episodes import run_exploration

    explore = {"slam": "oracle", "particles": 1, "coverage_goal": 1.0}
    goal = gym.make("PSlam/LCorridor-ExploreGoal-v0", config={"explore": explore, "max_sim_steps": 800})
    g = policy_episode(goal, None, 0, name="goal-0")
    f = run_exploration(gym.make("PSlam/LCorridor-Explore-v0", config=explore), "frontier", seed=0, max_steps=800)
    assert g.steps == f.steps and np.array_equal(g.travel, f.travel) and np.array_equal(g.coverage, f.coverage)


def test_teacher_actions_follow_the_frontier_rules():
    from pslam.agent.navigation.candidates import CANDIDATE_FEATURES
    from pslam.learning.training import teacher_actions

    K, F = 3, len(CANDIDATE_FEATURES)
    t = CANDIDATE_FEATURES.index("trusted_share")
    feats = np.zeros((2, K, F), np.float32)
    feats[0, :, t] = [0.9, 0.2, 0.0]          # env 0: the nearest frontier is already predicted
    feats[1, :, t] = [0.9, 0.8, 0.7]          # env 1: all are; fall back to the nearest
    obs = {"candidates": feats.reshape(2, -1), "mask": np.array([[1, 1, 1], [1, 1, 0]], np.int8)}
    assert teacher_actions(obs, "nearest", K).tolist() == [0, 0]
    assert teacher_actions(obs, "prediction-aware", K).tolist() == [1, 0]
    with pytest.raises(ValueError, match="warm_start"):
        TrainConfig(warm_start="oracle")


def test_parallel_evaluation_hands_out_the_largest_worlds_first():
    from pslam.learning.evaluation import _longest_first

    cells = [{"world": w} for w in ("gen:0", "gen:7", "office", "gen:0", "gen:1")]
    # bounding boxes: gen:0 290 m², gen:7 1068 m², gen:1 871 m²; a non-generated world first
    assert _longest_first(cells) == [2, 1, 4, 0, 3]


@pytest.mark.slow
def test_evaluation_in_worker_processes_equals_the_serial_run():
    settings = EvalSettings(particles=1, max_sim_steps=20)
    worlds = ["gen:6", "l_corridor"]                 # handed out in the other order (largest first)
    serial = evaluate(None, worlds, [0, 1], settings, explorers=("frontier", "goal-0"), progress=False)
    from pslam.experiments.engine import ProcessExecutor
    with ProcessExecutor(workers=2) as executor:
        pooled = evaluate(None, worlds, [0, 1], settings, explorers=("frontier", "goal-0"), progress=False,
                          executor=executor)

    def strip(r):
        return [{k: v for k, v in m.items() if k != "seconds"}
                for w in worlds for n in ("frontier", "goal-0") for m in r[w][n]]
    assert [m["seed"] for m in strip(pooled)] == [0, 1] * 4
    assert strip(serial) == strip(pooled)
