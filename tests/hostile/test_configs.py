"""Hostile env configs: strings where bools are expected, non-finite numbers, non-positive sizes,
sections that are not mappings. One check (:mod:`pslam.sim.options`) serves the simulator, the
exploration and the goal-selection envs; each error is a ``ValueError`` naming the option."""
import math

import gymnasium as gym
import pytest

import pslam  # noqa: F401  (registers the environments)
from pslam.sim.options import check_option, dataclass_from, merge_config
from pslam.sim.slam_env import PSlamEnv

WORLD = "l_corridor"


@pytest.mark.parametrize("config, match", [
    ({"noise": "no"}, r"config.noise: expected true or false, got 'no'"),       # 'no' is truthy
    ({"noise": 0}, r"config.noise: expected true or false"),
    ({"collision_penalty": math.nan}, r"config.collision_penalty: expected a finite number, got nan"),
    ({"control_period": math.inf}, r"config.control_period: expected a finite number"),
    ({"coverage_resolution": 0}, r"config.coverage_resolution: must be > 0"),
    ({"substeps": 2.5}, r"config.substeps: expected an integer, got 2.5"),
    ({"render": {"trajectory": "yes"}}, r"config.render.trajectory: expected true or false"),
    ({"robot": None}, r"config.robot: expected a mapping of options \(a section\), got NoneType None"),
    ({"lidar": "sick"}, r"config.lidar: expected a mapping of options \(a section\), got str 'sick'"),
    ({"render": [1, 2]}, r"config.render: expected a mapping of options \(a section\), got list"),
    ({"lidar": {"range_max": math.nan}}, r"config.lidar.range_max: expected a finite number"),
    ({"lidar": {"mount_x": "abc"}}, r"config.lidar.mount_x: expected a number, got 'abc'"),
    ({"gyro": {"rate_hz": "100"}}, r"config.gyro.rate_hz: expected a number"),
    ({"robot": {"wheel_radius": -1.0}}, r"config.robot.wheel_radius: must be a positive number"),
])
def test_simulator_config_errors_name_the_option(config, match):
    with pytest.raises(ValueError, match=match):
        PSlamEnv(WORLD, config=config)


def test_config_that_is_not_a_mapping_is_refused():
    with pytest.raises(ValueError, match=r"config: expected a mapping of options, got str"):
        PSlamEnv(WORLD, config="noise=False")
    env = PSlamEnv(WORLD, config=None)                       # None: the defaults
    assert env.noise is True
    env = PSlamEnv(WORLD, config={"noise": False, "robot": {}, "collision_penalty": 2})
    assert env.noise is False and env.config["collision_penalty"] == 2.0


def test_gym_make_passes_the_error_on():
    with pytest.raises(ValueError, match="config.noise"):
        gym.make("PSlam/LCorridor-v0", config={"noise": "no"})


@pytest.mark.parametrize("config, match", [
    ({"crop_resolution": 0.0}, r"config.crop_resolution: must be > 0, got 0.0"),
    ({"crop_resolution": -0.15}, r"config.crop_resolution: must be > 0"),
    ({"collision_penalty": math.nan}, r"config.collision_penalty: expected a finite number"),
    ({"time_penalty": -math.inf}, r"config.time_penalty: expected a finite number"),
    ({"prediction": "off"}, r"config.prediction: expected true or false"),
    ({"particles": 0}, r"config.particles: must be > 0"),
    ({"map_margin": -1}, r"config.map_margin: must be >= 0"),
    ({"sim": None}, r"config.sim: expected a mapping of options \(a section\)"),
    ({"predictor": "ends_fallback=true"}, r"config.predictor: expected a mapping of options"),
    ({"sim": {"noise": "no"}}, r"config.noise: expected true or false"),
])
def test_explore_config_errors_name_the_option(config, match):
    from pslam.tasks.explore_env import PSlamExploreEnv

    with pytest.raises(ValueError, match=match):
        PSlamExploreEnv(WORLD, config={"slam": "oracle", **config})


def test_explore_predictor_fields_are_checked_too():
    from pslam.tasks.explore_env import PSlamExploreEnv

    env = PSlamExploreEnv(WORLD, config={"slam": "oracle", "predictor": {"ends_fallback": "no"}})
    with pytest.raises(ValueError, match=r"config.predictor.ends_fallback: expected true or false, got 'no'"):
        env.reset(seed=0)


@pytest.mark.parametrize("config, match", [
    ({"explore": "oracle"}, r"config.explore: expected a mapping of options \(a section\)"),
    ({"explorer": None}, r"config.explorer: expected a mapping of options \(a section\)"),
    ({"candidates": 0}, r"config.candidates: must be > 0"),
    ({"candidates": 4.0}, r"config.candidates: expected an integer"),
    ({"skip_trusted": "false"}, r"config.skip_trusted: expected true or false"),
    ({"psi_trust": math.nan}, r"config.psi_trust: expected a finite number"),
    ({"explore": {"crop_resolution": 0}}, r"config.crop_resolution: must be > 0"),
])
def test_goal_config_errors_name_the_option(config, match):
    from pslam.tasks.goal_env import PSlamGoalEnv

    with pytest.raises(ValueError, match=match):
        PSlamGoalEnv(WORLD, config=config)


def test_goal_explorer_fields_are_checked_with_the_same_helper():
    from pslam.tasks.goal_env import PSlamGoalEnv

    with pytest.raises(ValueError, match=r"config.explorer.give_up_steps: expected an integer"):
        PSlamGoalEnv(WORLD, config={"explore": {"slam": "oracle"}, "explorer": {"give_up_steps": "many"}})
    with pytest.raises(ValueError, match=r"config.explorer.planner: set by the env"):
        PSlamGoalEnv(WORLD, config={"explore": {"slam": "oracle"}, "explorer": {"planner": {}}})


def test_the_helper_rules():
    assert check_option(1.0, 2, "x") == 2.0 and isinstance(check_option(1.0, 2, "x"), float)
    assert check_option(True, False, "x") is False
    assert check_option(None, "anything", "x") == "anything"          # None default: the consumer checks
    assert check_option(0.5, None, "x", optional=True) is None
    with pytest.raises(ValueError, match="x: expected a number, got True"):
        check_option(0.5, True, "x")                                   # a bool is no number here
    assert merge_config({"a": {"b": 1}}, {"a": {}}) == {"a": {"b": 1}}
    with pytest.raises(ValueError, match=r"cfg.a.c: unknown option \(known: b\)"):
        merge_config({"a": {"b": 1}}, {"a": {"c": 2}}, "cfg")

    from pslam.sim.lidar import LidarConfig
    assert dataclass_from(LidarConfig, {"num_beams": 90}, "lidar").num_beams == 90
    with pytest.raises(ValueError, match=r"config.lidar.beams: unknown option"):
        dataclass_from(LidarConfig, {"beams": 90}, "lidar")
    from pslam.agent.prediction.predictor import PredictorConfig  # a sub-config section, checked the same way
    pc = dataclass_from(PredictorConfig, {"registration": {"min_overlap": 40}}, "predictor")
    assert pc.registration.min_overlap == 40
    assert pc.registration.min_occupied == PredictorConfig().registration.min_occupied
    with pytest.raises(ValueError, match=r"config.predictor.registration.min_overlap: expected an integer"):
        dataclass_from(PredictorConfig, {"registration": {"min_overlap": "many"}}, "predictor")
    with pytest.raises(ValueError, match=r"config.predictor.features.nope: unknown option"):
        dataclass_from(PredictorConfig, {"features": {"nope": 1}}, "predictor")
