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


def _reference_step(pose, ticks, gyro, dt, wheel, use_gyro=True):
    """EncoderGyroOdometry.step as numpy operations (the reference of its compiled integration)."""
    mpt = 2.0 * math.pi * wheel.wheel_radius / wheel.ticks_per_rev
    left, right = (float(v) * mpt for v in np.asarray(ticks).reshape(2))
    g = np.asarray(gyro, np.float64).reshape(-1)
    dth = g * (dt / len(g)) if use_gyro and len(g) else np.array([(right - left) / wheel.track_width])
    heading = pose[2] + np.concatenate([[0.0], np.cumsum(dth)])
    mid = 0.5 * (heading[:-1] + heading[1:])
    ds = 0.5 * (left + right) / len(dth)
    return np.array([pose[0] + ds * np.cos(mid).sum(), pose[1] + ds * np.sin(mid).sum(),
                     float(wrap_angle(heading[-1]))])


@pytest.mark.parametrize("samples", [1, 5, 8, 10, 17, 130])
def test_encoder_gyro_odometry_equals_its_numpy_operations(samples):
    """Bit for bit, over random steps (headings across ±π, every sample count path)."""
    wheel = WheelParams(0.0975, 0.381, 500.0)
    rng = np.random.default_rng(samples)
    for use_gyro in (True, False):
        odo = EncoderGyroOdometry(wheel, pose=(1.0, -2.0, 3.1), use_gyro=use_gyro)
        pose = odo.pose.copy()
        for _ in range(300):
            ticks = rng.integers(-60, 60, 2)
            gyro = (rng.standard_normal(samples) * 3).astype(np.float32)
            want = _reference_step(pose, ticks, gyro, 0.1, wheel, use_gyro)
            got = odo.step(ticks, gyro, 0.1)
            assert np.array_equal(got, want)
            pose = want
