"""Motion models: noise-free sampling reproduces odometry, encoder + gyro integration."""
import math

import numpy as np
import pytest

from pslam.agent.slam.motion_model import (
    EncoderGyroOdometry,
    MotionConfig,
    WheelParams,
    motion_covariance,
    odometry_increment,
    sample_motion,
)
from pslam.core.geometry import wrap_angle

NOISELESS = MotionConfig(alphas=(0.0, 0.0, 0.0, 0.0), min_sd_xy=0.0, min_sd_theta=0.0)


def test_noise_free_sampling_reproduces_odometry():
    rng = np.random.default_rng(0)
    # a wiggly odometry path including a reverse and a turn on the spot
    t = np.linspace(0, 6, 120)
    odo = np.stack([np.cos(t) * t, np.sin(2 * t), np.unwrap(np.arctan2(np.cos(2 * t), 1 - np.sin(t)))], 1)
    odo[60:64] = odo[59] + np.array([[-0.05, 0, 0], [-0.1, 0, 0], [-0.1, 0, 0.5], [-0.1, 0, 1.0]])
    odo[:, 2] = wrap_angle(odo[:, 2])
    poses = np.tile(odo[0], (5, 1))
    for k in range(1, len(odo)):
        poses = sample_motion(poses, odo[k - 1], odo[k], NOISELESS, rng)
        assert np.allclose(poses[:, :2], odo[k, :2], atol=1e-9)
        assert np.allclose(np.cos(poses[:, 2] - odo[k, 2]), 1.0)


def test_backwards_decomposition():
    r1, tr, r2 = odometry_increment((0, 0, 0), (-0.5, 0.0, 0.1))
    assert tr == pytest.approx(-0.5) and r1 == pytest.approx(0.0) and r2 == pytest.approx(0.1)


def test_noise_scales_with_alphas_and_is_seeded():
    config = MotionConfig(alphas=(0.1, 0.0, 0.1, 0.0), min_sd_xy=0.0, min_sd_theta=0.0)
    a = sample_motion(np.zeros((2000, 3)), (0, 0, 0), (1.0, 0, 0), config, np.random.default_rng(3))
    b = sample_motion(np.zeros((2000, 3)), (0, 0, 0), (1.0, 0, 0), config, np.random.default_rng(3))
    assert np.array_equal(a, b)
    assert np.std(a[:, 0]) == pytest.approx(0.1, rel=0.1)       # a3 * |trans|
    assert np.std(a[:, 1]) == pytest.approx(0.0, abs=1e-12)     # no rotation noise for rot1 = 0
    cov = motion_covariance(np.zeros((1, 3)), 0.2, 1.0, 0.1, MotionConfig())[0]
    assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)


def test_encoder_gyro_odometry():
    wp = WheelParams(wheel_radius=0.1, track_width=0.4, ticks_per_rev=1000)
    od = EncoderGyroOdometry(wp)
    per_m = 1000 / (2 * math.pi * 0.1)
    # straight 1 m in 10 steps, gyro silent
    for _ in range(10):
        od.step([round(0.1 * per_m), round(0.1 * per_m)], np.zeros(5), 0.1)
    assert od.pose == pytest.approx([1.0, 0.0, 0.0], abs=2e-3)
    # quarter circle of radius 1 m at 0.5 rad/s: heading from the gyro, distance from the wheels
    od = EncoderGyroOdometry(wp)
    steps, dt = 100, math.pi / 2 / 0.5 / 100
    arc = 1.0 * 0.5 * dt
    for _ in range(steps):
        left, right = arc * (1 - 0.2), arc * (1 + 0.2)          # wheels at r -/+ track/2
        od.step([left * per_m, right * per_m], np.full(10, 0.5), dt)
    assert od.pose == pytest.approx([1.0, 1.0, math.pi / 2], abs=2e-3)
    # the gyro, not the wheel difference, sets the heading
    od = EncoderGyroOdometry(wp)
    od.step([100, 300], np.zeros(4), 0.1)
    assert od.pose[2] == 0.0
