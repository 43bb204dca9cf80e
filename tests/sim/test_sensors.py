"""Encoder and gyro noise statistics match their configuration; parameter validation."""
import dataclasses
import math

import numpy as np
import pytest

from pslam.sim.robot import RobotParams
from pslam.sim.sensors import EncoderParams, Gyro, GyroParams, WheelEncoders


def test_encoder_ticks_are_exact_integers_when_noiseless():
    p = RobotParams()
    enc = WheelEncoders(EncoderParams(), p.metres_per_tick)
    enc.reset(None)
    total = np.zeros(2, np.int64)
    for _ in range(1000):
        total += enc.step([0.0123456, 0.0654321], None)
    # quantisation never accumulates: the total is floor(true travel / tick)
    np.testing.assert_array_equal(total, np.floor(np.array([12.3456, 65.4321]) / p.metres_per_tick + 1e-9))


def test_encoder_proportional_noise_and_scale_error_statistics():
    params = EncoderParams(noise_std=0.02, scale_error_std=0.01)
    mpt = 1e-6
    rng = np.random.default_rng(0)
    ratios, scales = [], []
    for _ in range(400):
        enc = WheelEncoders(params, mpt)
        enc.reset(rng)
        scales.append(enc.scale.copy())
        for _ in range(20):
            ticks = enc.step([0.1, 0.1], rng)
            ratios.append(ticks * mpt / (0.1 * enc.scale))
    scales, ratios = np.array(scales), np.array(ratios)
    assert np.std(scales) == pytest.approx(0.01, rel=0.1)
    assert np.mean(ratios) == pytest.approx(1.0, abs=2e-3)
    assert np.std(ratios) == pytest.approx(0.02, rel=0.05)


def test_gyro_white_noise_and_bias_walk_statistics():
    params = GyroParams(rate_hz=100.0, noise_density=1e-3, bias_walk=2e-3, initial_bias_std=0.0)
    rng = np.random.default_rng(1)
    gyro = Gyro(params, control_period=0.1)
    assert gyro.samples_per_step == 10 and gyro.dt == pytest.approx(0.01)
    # many independent runs of 10 s standing still
    final_bias, white = [], []
    for _ in range(300):
        gyro.reset(rng)
        for _ in range(100):
            m = gyro.step(np.zeros(10), rng)
        final_bias.append(gyro.bias)
        white.append(m[-1] - gyro.bias)
    # bias random walk: std after T seconds = bias_walk * sqrt(T)
    assert np.std(final_bias) == pytest.approx(2e-3 * math.sqrt(10.0), rel=0.12)
    # white noise per sample: noise_density * sqrt(rate)
    assert np.std(white) == pytest.approx(1e-3 * 10.0, rel=0.12)


def test_gyro_initial_bias_and_noiseless_mode():
    rng = np.random.default_rng(2)
    gyro = Gyro(GyroParams(initial_bias_std=0.01), 0.1)
    biases = []
    for _ in range(2000):
        gyro.reset(rng)
        biases.append(gyro.bias)
    assert np.std(biases) == pytest.approx(0.01, rel=0.06)
    gyro.reset(None)
    np.testing.assert_array_equal(gyro.step(np.full(10, 0.5), None), np.full(10, 0.5, np.float32))


@pytest.mark.parametrize("cls,kwargs,field", [
    (RobotParams, {"wheel_radius": -1.0}, "robot.wheel_radius"),
    (RobotParams, {"ticks_per_rev": 0}, "robot.ticks_per_rev"),
    (EncoderParams, {"noise_std": float("nan")}, "encoder.noise_std"),
    (GyroParams, {"rate_hz": 0}, "gyro.rate_hz"),
    (GyroParams, {"bias_walk": -1e-3}, "gyro.bias_walk"),
])
def test_parameter_validation_names_the_field(cls, kwargs, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        cls(**kwargs)


@pytest.mark.parametrize("cls,field", [(RobotParams, "radius"), (EncoderParams, "noise_std"),
                                       (GyroParams, "rate_hz")])
def test_parameters_are_frozen(cls, field):
    params = cls()
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(params, field, 1.0)
    assert getattr(dataclasses.replace(params, **{field: 1.0}), field) == 1.0
