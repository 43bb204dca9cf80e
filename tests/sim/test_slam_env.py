"""The simulator environment: odometry, slip, determinism, API contract, checkers."""
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import pslam  # noqa: F401  (registers the environments)
from pslam.core.geometry import wrap_angle
from pslam.sim.slam_env import PSlamEnv
from pslam.sim.world.world import world_from_dict

BIG_BOX = {
    "name": "big_box", "bounds": [-1, -1, 41, 41],
    "poses": {"start": [20, 20, 0]},
    "walls": [{"points": [[0, 0], [40, 0], [40, 40], [0, 40]], "closed": True, "color": [200, 30, 30]}],
}
SMALL_BOX = {
    "name": "small_box", "bounds": [-0.5, -0.5, 6.5, 4.5],
    "poses": {"start": [3, 2, 0]},
    "walls": [{"points": [[0, 0], [6, 0], [6, 4], [0, 4]], "closed": True, "color": [30, 200, 30]}],
}


def integrate_odometry(env, actions, seed=0):
    """Drive ``actions``; return (true poses, dead-reckoned poses from encoder ticks + gyro)."""
    obs, info = env.reset(seed=seed)
    p = env.unwrapped.robot.params
    gyro_dt = env.unwrapped.gyro.dt
    x, y, th = info["pose"]
    est, true = [(x, y, th)], [tuple(info["pose"])]
    for a in actions:
        obs, _, _, _, info = env.step(a)
        dl, dr = obs["encoder_ticks"] * p.metres_per_tick
        ds = 0.5 * (dl + dr)   # differential drive (Thrun, Burgard, Fox, Probabilistic Robotics): (left + right) / 2
        dth = float(np.sum(obs["gyro"], dtype=np.float64)) * gyro_dt   # yaw from the gyro
        x += ds * math.cos(th + 0.5 * dth)
        y += ds * math.sin(th + 0.5 * dth)
        th += dth
        est.append((x, y, th))
        true.append(tuple(info["pose"]))
    return np.array(true), np.array(est)


def test_noiseless_odometry_integrates_to_true_pose_in_open_space():
    env = PSlamEnv(world_from_dict(BIG_BOX), config={"noise": False})
    t = np.arange(400) * 0.1
    actions = np.stack([0.6 + 0.3 * np.sin(t / 3), 0.25 * np.cos(t / 2)], -1).astype(np.float32)
    true, est = integrate_odometry(env, actions)
    travelled = np.sum(np.hypot(*np.diff(true[:, :2], axis=0).T))
    assert travelled > 20.0
    err = np.hypot(*(true[:, :2] - est[:, :2]).T)
    assert err.max() < 0.01, f"odometry error {err.max():.4f} m after {travelled:.1f} m"
    dth = np.abs(wrap_angle(true[:, 2] - est[:, 2]))
    assert dth.max() < 1e-4


def test_wheels_slip_against_a_wall_and_odometry_diverges():
    env = PSlamEnv(world_from_dict(SMALL_BOX), config={"noise": False})
    actions = np.tile(np.array([[1.0, 0.0]], np.float32), (80, 1))   # 8 s at full speed toward x = 6
    true, est = integrate_odometry(env, actions)
    assert true[-1, 0] == pytest.approx(6 - 0.267 - 0.02, abs=0.01)   # stopped by the wall
    assert est[-1, 0] - true[-1, 0] > 2.0                               # ticks kept counting
    assert env.unwrapped.robot.pose.x < 6


def test_collision_reported_and_penalised():
    env = PSlamEnv(world_from_dict(SMALL_BOX), config={"noise": False, "collision_penalty": 2.0})
    env.reset(seed=0)
    collided = []
    for _ in range(60):
        _, r, _, _, info = env.step(np.array([1.0, 0.0], np.float32))
        collided.append(info["collision"])
        if info["collision"]:
            assert r == pytest.approx(info["new_area"] - 2.0)
    assert not collided[0] and collided[-1]


def test_reward_is_newly_seen_floor_area():
    env = PSlamEnv(world_from_dict(SMALL_BOX), config={"noise": False, "lidar": {"num_beams": 360, "fov_deg": 360}})
    _, info = env.reset(seed=0)
    # a 360° scan in a convex room sees the whole floor at once (24 m², minus raster wall cells)
    assert info["seen_area"] == pytest.approx(24.0, rel=0.08)
    _, r, _, _, info = env.step(np.array([0.2, 0.0], np.float32))
    assert r == pytest.approx(0.0, abs=1e-9)
    cov = env.coverage                     # the running count is the raster's
    assert info["seen_area"] == np.count_nonzero(cov.seen) * cov.spec.cell_area > 0
    env.reset(seed=1)
    assert cov.seen_area == np.count_nonzero(cov.seen) * cov.spec.cell_area


def test_seeded_episodes_are_identical():
    def run(seed):
        env = PSlamEnv(world_from_dict(SMALL_BOX))
        obs, info = env.reset(seed=seed)
        out = [obs]
        rng = np.random.default_rng(123)
        for _ in range(50):
            obs, r, *_ , info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            out.append({**obs, "r": np.array(r), "pose": info["pose"]})
        return out

    a, b, c = run(7), run(7), run(8)
    for oa, ob in zip(a, b):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
    assert any(not np.array_equal(oa["lidar_ranges"], oc["lidar_ranges"]) for oa, oc in zip(a, c))


def test_bad_actions():
    env = PSlamEnv(world_from_dict(SMALL_BOX))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0], np.float32))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, np.inf], np.float32))
    with pytest.raises(ValueError, match="2 values"):
        env.step(np.array([0.0, 0.0, 1.0], np.float32))
    _, _, _, _, info = env.step(np.array([50.0, 0.0], np.float32))   # clipped, no error


def test_bad_config_and_start_pose():
    with pytest.raises(ValueError, match="config.lidarr"):
        PSlamEnv(world_from_dict(SMALL_BOX), config={"lidarr": {}})
    with pytest.raises(ValueError, match="config.lidar"):
        PSlamEnv(world_from_dict(SMALL_BOX), config={"lidar": {"beams": 3}})
    env = PSlamEnv(world_from_dict(SMALL_BOX), config={"start": [0.1, 2.0, 0.0]})
    with pytest.raises(ValueError, match="inside a wall"):
        env.reset(seed=0)
    env = PSlamEnv(world_from_dict(SMALL_BOX), config={"start": "nowhere"})
    with pytest.raises(ValueError, match="no pose 'nowhere'"):
        env.reset(seed=0)


def test_random_start_is_free_and_seeded():
    env = PSlamEnv(world_from_dict(SMALL_BOX), config={"start": "random"})
    p1 = env.reset(seed=3)[1]["pose"]
    p2 = env.reset(seed=3)[1]["pose"]
    np.testing.assert_array_equal(p1, p2)
    assert 0.3 < p1[0] < 5.7 and 0.3 < p1[1] < 3.7


def test_wheel_action_mode_turns_in_place():
    env = PSlamEnv(world_from_dict(SMALL_BOX), config={"noise": False, "action_mode": "wheels"})
    env.reset(seed=0)
    for _ in range(30):
        _, _, _, _, info = env.step(np.array([-0.3, 0.3], np.float32))
    assert np.hypot(info["pose"][0] - 3, info["pose"][1] - 2) < 1e-6
    assert abs(info["pose"][2]) > 0.5


def test_render_rgb_array():
    env = PSlamEnv(world_from_dict(SMALL_BOX), render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert (frame != 255).any()


@pytest.mark.parametrize("env_id", ["PSlam/Office-v0", "PSlam/LCorridor-v0",
                                    pytest.param("PSlam/RandomOffice-v0", marks=pytest.mark.slow)])  # > 2 s
def test_registered_envs_pass_both_checkers(env_id):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id, render_mode="rgb_array")
    assert env.spec.max_episode_steps is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(env.unwrapped, skip_render_check=False)
        sb3_check(env.unwrapped, warn=True)
    obs, info = env.reset(seed=0)
    assert "pose" in info and not any("pose" in k for k in obs)
    env.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec("PSlam/LCorridor-v0", num_envs=2, vectorization_mode=mode)
    obs, _ = envs.reset(seed=[1, 2])
    assert obs["lidar_ranges"].shape == (2, 181)
    obs, r, term, trunc, _ = envs.step(np.zeros((2, 2), np.float32))
    assert r.shape == (2,)
    envs.close()


@pytest.mark.parametrize("heading_deg", [0.0, 30.0, -60.0, 80.0])
def test_no_tunnelling_through_a_thin_wall_at_top_speed(heading_deg):
    world = world_from_dict({
        "name": "thin", "bounds": [-1, -1, 11, 11], "poses": {"start": [2, 5, heading_deg]},
        "walls": [{"points": [[0, 0], [10, 0], [10, 10], [0, 10]], "closed": True},
                  {"points": [[4, 0], [4, 10]]}],   # a zero-thickness wall between x < 4 and x > 4
    })
    env = PSlamEnv(world, config={"noise": False, "robot": {"max_accel": 5.0}})
    env.reset(seed=0)
    for _ in range(100):     # into the wall, then scraping along it into the corner
        _, _, _, _, info = env.step(np.array([1.0, 0.0], np.float32))
        assert info["pose"][0] < 4.0 - 0.267 - 0.02 + 0.005      # radius + wall radius, ≤ 5 mm overlap
    assert info["collision"]


def test_ros_map_world_runs_in_the_env(tmp_path):
    from pslam.core.geometry import GridSpec
    from pslam.core.tristate import FREE, OCCUPIED
    from pslam.io.rosmap import write_ros_map

    occ = np.full((80, 120), FREE, np.int8)
    occ[5, 5:115] = occ[74, 5:115] = OCCUPIED
    occ[5:75, 5] = occ[5:75, 114] = OCCUPIED
    occ[5:50, 60] = OCCUPIED
    yaml_path, _ = write_ros_map(tmp_path / "map", occ, GridSpec(0.05, -1.0, -2.0, 120, 80))
    env = gym.make("PSlam/Office-v0", world=str(yaml_path))
    obs, info = env.reset(seed=0)
    ranges = obs["lidar_ranges"]
    assert (ranges[ranges > 0] < 6.0).all()      # closed room: every beam hits a wall
    env.step(np.zeros(2, np.float32))


def test_generator_seeds_draw_named_generated_offices():
    """``generator_seeds=[lo, hi)``: every reset's floor is ``generate_office(seed)`` for a seed in range."""
    from pslam.sim.slam_env import PSlamEnv
    from pslam.sim.world.office_generator import generate_office

    env = PSlamEnv("random", config={"generator_seeds": [5, 7], "noise": False})
    names = []
    for k in range(4):
        env.reset(seed=k)
        names.append(env.world.name)
    assert set(names) <= {"office_seed5", "office_seed6"} and len(set(names)) == 2
    assert env.world.to_dict() == generate_office(int(names[-1][len("office_seed"):])).to_dict()
    for bad in ([3, 3], [-1, 4], [1.5, 3], "x", [1]):
        with pytest.raises(ValueError, match="generator_seeds"):
            PSlamEnv("random", config={"generator_seeds": bad})
