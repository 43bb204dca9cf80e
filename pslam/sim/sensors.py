"""Proprioceptive sensors: wheel encoders and a fibre-optic-like gyro.

Both draw their noise only from the ``np.random.Generator`` passed to them (the env's
``np_random``) and draw a fixed number of samples per control step, so that an episode is
reproduced bit for bit by the same seed and actions. ``rng=None`` makes them noiseless.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class EncoderParams:
    """Wheel-encoder noise.

    ``noise_std``: proportional white noise on each wheel's travel per control step
    (measured = true · (1 + N(0, noise_std))). ``scale_error_std``: per-episode systematic error
    of each wheel's effective radius (drawn at reset), the main source of odometry drift on real
    robots. Slip is not a parameter: it comes from the physics (see :mod:`pslam.sim.robot`).
    """

    noise_std: float = 0.01
    scale_error_std: float = 0.002

    def __post_init__(self):
        for name in ("noise_std", "scale_error_std"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"encoder.{name}: must be a number >= 0, got {v!r}")


class WheelEncoders:
    """Integer tick counters on the left and right wheels.

    The counters accumulate wheel surface travel in ticks (``ticks_per_rev`` per revolution of a
    wheel of radius ``wheel_radius``); each step reports the change of ``floor(count)``, so the
    quantisation never accumulates drift.
    """

    def __init__(self, params: EncoderParams, metres_per_tick: float):
        self.params = params
        self.metres_per_tick = metres_per_tick
        self.reset(None)

    def reset(self, rng: np.random.Generator | None) -> None:
        """Zero the counters and draw this episode's wheel scale errors."""
        self._count = np.zeros(2)                 # continuous tick counts [left, right]
        self._reported = np.zeros(2, np.int64)
        if rng is None:
            self.scale = np.ones(2)
        else:
            self.scale = 1.0 + self.params.scale_error_std * rng.standard_normal(2)

    def step(self, travel_lr, rng: np.random.Generator | None) -> np.ndarray:
        """Feed the wheels' true surface travel (m, ``[left, right]``) over one control step;
        returns the tick increments ``int32 (2,)``."""
        travel = np.asarray(travel_lr, float) * self.scale
        if rng is not None:
            travel = travel * (1.0 + self.params.noise_std * rng.standard_normal(2))
        self._count += travel / self.metres_per_tick
        now = np.floor(self._count).astype(np.int64)
        delta = now - self._reported
        self._reported = now
        return delta.astype(np.int32)


@dataclass(frozen=True)
class GyroParams:
    """Yaw-rate gyro (FOG-like) parameters.

    ``rate_hz``: sample rate (≥ one sample per control step). ``noise_density``: angle random
    walk, rad/s/√Hz (per-sample white-noise std = noise_density·√rate_hz). ``bias_walk``:
    bias random walk, rad/s/√s. ``initial_bias_std``: bias at reset, rad/s. Defaults are a
    modest tactical-grade FOG (a KVH DSP-3000 is ~30× better), so that heading drift matters.
    """

    rate_hz: float = 100.0
    noise_density: float = 5e-4
    bias_walk: float = 1e-4
    initial_bias_std: float = 1e-3

    def __post_init__(self):
        if not (isinstance(self.rate_hz, (int, float)) and math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"gyro.rate_hz: must be a positive number, got {self.rate_hz!r}")
        for name in ("noise_density", "bias_walk", "initial_bias_std"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"gyro.{name}: must be a number >= 0, got {v!r}")


class Gyro:
    """Samples the body's yaw rate ``K`` times per control step with white noise and a drifting bias."""

    def __init__(self, params: GyroParams, control_period: float):
        self.params = params
        self.samples_per_step = max(1, int(round(control_period * params.rate_hz)))
        self.dt = control_period / self.samples_per_step   #: seconds between samples
        self.bias = 0.0

    def reset(self, rng: np.random.Generator | None) -> None:
        """Draw the initial bias (zero when noiseless)."""
        self.bias = 0.0 if rng is None else float(self.params.initial_bias_std * rng.standard_normal())

    def step(self, true_rates: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Given the true yaw rate (rad/s) at each of the ``K`` sample instants of the step,
        return the measured rates ``float32 (K,)``."""
        rates = np.asarray(true_rates, float)
        if rng is None:
            return rates.astype(np.float32)
        p = self.params
        k = self.samples_per_step
        walk = self.bias + np.cumsum(p.bias_walk * math.sqrt(self.dt) * rng.standard_normal(k))
        self.bias = float(walk[-1])
        white = p.noise_density * math.sqrt(1.0 / self.dt) * rng.standard_normal(k)
        return (rates + walk + white).astype(np.float32)
