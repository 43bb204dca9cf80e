"""The exploration env's fast training mode (``config={"slam": "oracle"}``): mapping at the true
pose (:class:`pslam.agent.known_pose.KnownPoseAgent`), the incremental reward / observation, and
the default RBPF mode left as it was."""
import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import pslam  # noqa: F401  (registers the environments)
from pslam.agent.slam.occupancy_grid import MapStore
from pslam.agent.slam.rbpf import RBPFConfig
from pslam.core.tristate import downsample_tristate

CORRIDOR = "PSlam/LCorridor-Explore-v0"


def make(env_id=CORRIDOR, **config):
    return gym.make(env_id, config={"slam": "oracle", **config})


def action(k: int) -> np.ndarray:
    return np.array([0.7, 0.3 * np.sin(k / 5)], np.float32)


def full_views(agent):
    """The agent's coarse maps recomputed from scratch, as PSlamAgent.combined computes them."""
    observed, spec = downsample_tristate(agent.grid.tri_state(), agent.config.prediction_factor, agent.grid.spec)
    predicted = np.full(observed.shape, -1, np.int8)
    if agent.predictor is not None and agent.predictor.spec == spec:
        view = agent.predictor.view(observed)
        predicted[observed < 0] = view[observed < 0]
    return observed, predicted, spec


def test_oracle_map_equals_a_known_pose_map_built_from_the_same_run():
    env = make()
    e = env.unwrapped
    scans = []                                    # the simulator's lidar readings, as the agent got them

    def recording(fn):
        def wrapper(*a, **k):
            out = fn(*a, **k)
            scans.append(out[0]["lidar_ranges"].copy())
            return out
        return wrapper

    e.sim.reset, e.sim.step = recording(e.sim.reset), recording(e.sim.step)
    obs, info = env.reset(seed=2)
    poses = [info["pose"].copy()]
    for k in range(40):
        obs, _, _, _, info = env.step(action(k))
        poses.append(info["pose"].copy())
        assert info["pose_error_m"] == 0.0
        np.testing.assert_array_equal(info["pose_estimate"], info["pose"])
    m = e.config["map_margin"]
    x0, y0, x1, y1 = e.sim.world.bounds
    store = MapStore(replace(RBPFConfig().grid, bounds=(x0 - m, y0 - m, x1 + m, y1 + m)))
    grid = store.new_grid()
    angles, max_range = e.sim.lidar.config.angles(), e.sim.lidar.config.range_max
    assert len(scans) == len(poses) == 41
    for pose, ranges in zip(poses, scans):
        grid.integrate_scan(pose, ranges, angles, max_range)
    fine, spec = e.agent.tri_state()
    assert spec == grid.spec
    np.testing.assert_array_equal(fine, grid.tri_state())
    observed, _, coarse_spec = e.agent.combined()
    expected, expected_spec = downsample_tristate(grid.tri_state(), e.config["prediction_factor"], grid.spec)
    assert coarse_spec == expected_spec == e.eval_spec
    np.testing.assert_array_equal(observed, expected)


@pytest.mark.parametrize("capacity", [4096, 1])
def test_known_pose_views_match_their_full_recomputation_and_the_changed_region(capacity):
    """The incrementally kept coarse maps equal the full recomputation at every step, and nothing
    changed outside the region the agent reports (predictor steps included); with a change log
    too small for a scan, through the scan's bounding box."""
    from pslam.agent.slam.occupancy_grid import ChangeLog

    env = make()
    e = env.unwrapped
    env.reset(seed=0)
    e.agent._changes = ChangeLog(e.agent._lut, capacity)
    overflows = 0
    before = e.agent.combined()
    windows = 0
    for k in range(60):
        env.step(action(k))
        agent = e.agent
        overflows += agent._changes.overflowed
        observed, predicted, spec = agent.combined()
        full_obs, full_pred, full_spec = full_views(agent)
        assert spec == full_spec
        np.testing.assert_array_equal(observed, full_obs)
        np.testing.assert_array_equal(predicted, full_pred)
        region = agent.changed_region()
        assert region is not None                 # fixed map extent: only the first scan recomputes all
        outside = np.ones(observed.shape, bool)
        outside[region] = False
        windows += outside.any()
        np.testing.assert_array_equal(observed[outside], before[0][outside])
        np.testing.assert_array_equal(predicted[outside], before[1][outside])
        before = (observed, predicted)
    assert windows == 60
    assert overflows == (60 if capacity == 1 else 0)
    assert agent.predictor is not None and agent.predictor.layer.counts()["active"] > 0


def test_known_pose_agent_on_a_growing_grid():
    """Without fixed bounds the grid grows; the views are then recomputed in full, still right."""
    from pslam.agent.agent import AgentConfig
    from pslam.agent.known_pose import KnownPoseAgent
    from pslam.agent.slam.motion_model import WheelParams

    sim = make().unwrapped.sim
    obs, info = sim.reset(seed=0)
    rp = sim.robot_params
    agent = KnownPoseAgent(WheelParams(rp.wheel_radius, rp.track_width, rp.ticks_per_rev), sim.lidar.config.angles(),
                           sim.lidar.config.range_max, sim.control_period, info["pose"],
                           config=AgentConfig(predict_every=5))
    agent.observe(obs, info["pose"])
    versions, full_steps = {agent.store.version}, 0
    for k in range(40):
        obs, _, _, _, info = sim.step(action(k))
        agent.observe(obs, info["pose"])
        versions.add(agent.store.version)
        full_steps += agent.changed_region() is None
        observed, predicted, spec = agent.combined()
        full_obs, full_pred, full_spec = full_views(agent)
        assert spec == full_spec
        np.testing.assert_array_equal(observed, full_obs)
        np.testing.assert_array_equal(predicted, full_pred)
    assert len(versions) > 1 and 0 < full_steps < 40
    np.testing.assert_array_equal(agent.pose, info["pose"])


@pytest.mark.parametrize("reward", ["prediction", "coverage"])
def test_incremental_reward_and_observation_equal_the_full_recomputation(reward):
    """Rewards bit for bit, observations and info: the window update against the env's full
    recomputation (the agent made to report 'anything may have changed' every step)."""
    from pslam.agent.navigation.exploration import FrontierExplorer

    def run(full: bool):
        env = make(reward=reward, wrong_weight=2.0)
        e = env.unwrapped
        obs, info = env.reset(seed=0)
        if full:
            e.agent.changed_region = lambda: None
        explorer = FrontierExplorer()
        out = [(obs, 0.0, info)]
        for _ in range(150):
            observed, _, spec = e.agent.combined()
            obs, r, _, _, info = env.step(explorer(observed, spec, info["pose_estimate"]))
            out.append((obs, r, info))
        return out

    inc, full = run(False), run(True)
    for (o1, r1, i1), (o2, r2, i2) in zip(inc, full):
        assert r1 == r2
        np.testing.assert_array_equal(o1["map"], o2["map"])
        np.testing.assert_array_equal(o1["state"], o2["state"])
        for key in i1:
            if isinstance(i1[key], np.ndarray):
                np.testing.assert_array_equal(i1[key], i2[key])
            else:
                assert i1[key] == i2[key], key
    assert sum(r for _, r, _ in inc) > 5.0                                   # it explored
    assert max(i["predicted_area_m2"] for _, _, i in inc) > 2.0               # and predicted
    assert inc[-1][2]["cells_scored"] > 100


def test_seeded_oracle_episodes_are_identical():
    def run():
        env = make()
        obs, info = env.reset(seed=4)
        out = [(obs["map"].copy(), obs["state"].copy(), 0.0, info["pose"].copy())]
        for k in range(40):
            obs, r, _, _, info = env.step(action(k))
            out.append((obs["map"].copy(), obs["state"].copy(), r, info["pose"].copy()))
        return out

    for a, b in zip(run(), run()):
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert a[2] == b[2]
        np.testing.assert_array_equal(a[3], b[3])


def test_both_modes_share_the_simulator_and_the_odometry():
    """The simulator's stream does not depend on the agent: the same seed and actions give the
    same true poses and the same dead reckoning (odometry pose, the observation's speed and yaw
    rate) in both modes."""
    def run(slam):
        env = gym.make(CORRIDOR, config={"slam": slam, "particles": 3})
        obs, info = env.reset(seed=5)
        out = []
        for k in range(25):
            obs, _, _, _, info = env.step(action(k))
            out.append((info["pose"].copy(), env.unwrapped.agent.odometry_pose, obs["state"][:3].copy()))
        return out

    for (p1, d1, s1), (p2, d2, s2) in zip(run("oracle"), run("rbpf")):
        np.testing.assert_array_equal(p1, p2)
        np.testing.assert_array_equal(d1, d2)
        np.testing.assert_array_equal(s1, s2)


#: PSlam/Office-Explore-v0, particles 5, reset(seed=3), 40 steps of ``action(k)``: the rewards of the
#: RBPF mode recorded before the oracle mode existed (re-record only on a deliberate change of the
#: RBPF agent, predictor or reward).
RBPF_REFERENCE_REWARDS = [
    1.8200000000000003, 7.170000000000002, 1.4100000000000004, 0.8800000000000002, 1.1500000000000001,
    1.0100000000000002, 0.5600000000000002, 0.4000000000000001, 0.31000000000000005, 3.710000000000001,
    0.22000000000000006, 0.010000000000000004, 0.19000000000000003, 0.3600000000000001, 0.5700000000000001,
    0.28, 0.13, 0.07000000000000002, 0.4900000000000001, 0.33, 0.55, 0.010000000000000004, 0.6000000000000001,
    -0.9299999999999999, -0.6699999999999999, 0.2400000000000002, -0.64, -0.91, -0.3899999999999999,
    0.030000000000000034, -0.71, -0.96, -0.6199999999999999, -0.75, -0.72, -0.81, -0.5299999999999998,
    -0.9199999999999999, -0.59, 7.940000000000003,
]


def test_default_rbpf_mode_is_unchanged():
    from pslam.agent.agent import PSlamAgent

    env = gym.make("PSlam/Office-Explore-v0", config={"particles": 5})
    assert env.unwrapped.config["slam"] == "rbpf"
    env.reset(seed=3)
    assert isinstance(env.unwrapped.agent, PSlamAgent)
    rewards = []
    for k in range(40):
        _, r, _, _, info = env.step(action(k))
        rewards.append(r)
    assert rewards == RBPF_REFERENCE_REWARDS
    assert info["coverage"] == pytest.approx(0.27859483349843783, abs=1e-15)
    assert info["hypotheses"] == {"active": 4, "confirmed": 0, "retired": 0}


def test_oracle_mode_passes_both_checkers():
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = make()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped)
        sb3_check(env.unwrapped, warn=True)
    obs, info = env.reset(seed=0)
    assert obs["map"].shape == (4, 64, 64) and env.observation_space.contains(obs)
    assert info["pose_error_m"] == 0.0


def test_bad_slam_mode():
    with pytest.raises(ValueError, match="config.slam"):
        gym.make(CORRIDOR, config={"slam": "gmapping"})
