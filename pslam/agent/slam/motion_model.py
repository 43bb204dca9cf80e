"""Motion models: odometry from wheel encoders + gyro, and the sampling odometry model.

Odometry sources
----------------
* :class:`EncoderGyroOdometry` integrates the simulator's wheel encoders and fibre-optic gyro
  (FOG): the forward displacement of a step is the mean of the two wheels' arc lengths,
  ``(left + right) / 2`` with ``arc = ticks * 2 pi r / ticks_per_rev``, and the heading change comes
  from the FOG gyro (the yaw-rate samples times their spacing), not from the wheel difference. The
  step is integrated over the gyro samples (the displacement is spread evenly over them, each piece
  taken at the heading mid-way through its sample: second-order accurate, the chord-vs-arc error
  of a piece turning by d is a factor d^2 / 24).
* CARMEN logs give odometry poses directly (:mod:`pslam.io.carmen`).

Sampling
--------
:func:`sample_motion` is ``sample_motion_model_odometry`` of Probabilistic Robotics (table 5.6):
the odometry increment between two odometry poses is decomposed into ``rot1, trans, rot2``, each is
perturbed with zero-mean Gaussian noise of standard deviation

    sd(rot1)  = a1 |rot1| + a2 |trans|
    sd(trans) = a3 |trans| + a4 (|rot1| + |rot2|)
    sd(rot2)  = a1 |rot2| + a2 |trans|

(the book writes variances ``a1 rot1^2 + a2 trans^2``; we use standard deviations, so the alphas
read "rad per rad", "rad per m", ...), and the noisy increment is applied to each particle. Motion
that is mostly backwards is decomposed with a negative translation and a small ``rot1``, not a half
turn. With all alphas zero the particle follows the odometry exactly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from pslam.core.geometry import wrap_angle


@dataclass(frozen=True)
class MotionConfig:
    """Odometry noise ``alphas = (a1, a2, a3, a4)`` (rad/rad, rad/m, m/m, m/rad) plus optional
    floors ``min_sd_xy`` (m) / ``min_sd_theta`` (rad) added to every step that moves."""

    alphas: tuple[float, float, float, float] = (0.05, 0.02, 0.01, 0.002)
    min_sd_xy: float = 0.005
    min_sd_theta: float = 0.002
    min_trans_for_rot1: float = 0.01
    """Below this translation (m) the turn is not split into rot1 / rot2 for the noise."""


def odometry_increment(prev, cur) -> tuple[float, float, float]:
    """``(rot1, trans, rot2)`` taking odometry pose ``prev`` exactly to ``cur`` (mostly backwards
    motion gives ``trans < 0`` and a small ``rot1``)."""
    x0, y0, t0 = (float(v) for v in prev)
    x1, y1, t1 = (float(v) for v in cur)
    dx, dy = x1 - x0, y1 - y0
    trans = math.hypot(dx, dy)
    rot1 = float(wrap_angle(math.atan2(dy, dx) - t0)) if trans > 0.0 else 0.0
    if abs(rot1) > math.pi / 2:
        rot1 = float(wrap_angle(rot1 - math.pi))
        trans = -trans
    rot2 = float(wrap_angle(t1 - t0 - rot1))
    return rot1, trans, rot2


def noise_sds(rot1: float, trans: float, rot2: float, config: MotionConfig) -> tuple[float, float, float]:
    """Standard deviations of (rot1, trans, rot2). For a translation below ``min_trans_for_rot1``
    the direction of motion is meaningless, so the whole turn is counted as ``rot2`` (else a jitter
    of a few mm would produce huge rot1/rot2 noise)."""
    if abs(trans) < config.min_trans_for_rot1:
        rot2 = float(wrap_angle(rot1 + rot2))
        rot1 = 0.0
    a1, a2, a3, a4 = config.alphas
    return (a1 * abs(rot1) + a2 * abs(trans),
            a3 * abs(trans) + a4 * (abs(rot1) + abs(rot2)),
            a1 * abs(rot2) + a2 * abs(trans))


def apply_increment(poses: np.ndarray, rot1, trans, rot2) -> np.ndarray:
    """Apply (possibly per-particle arrays of) ``rot1, trans, rot2`` to poses ``(N, 3)``."""
    p = np.asarray(poses, np.float64)
    h = p[..., 2] + rot1
    out = np.empty_like(p)
    out[..., 0] = p[..., 0] + trans * np.cos(h)
    out[..., 1] = p[..., 1] + trans * np.sin(h)
    out[..., 2] = wrap_angle(h + rot2)
    return out


def sample_motion(poses: np.ndarray, prev_odom, cur_odom, config: MotionConfig,
                  rng: np.random.Generator) -> np.ndarray:
    """Draw new particle poses ``(N, 3)`` given the odometry poses before and after the step."""
    poses = np.asarray(poses, np.float64).reshape(-1, 3)
    rot1, trans, rot2 = odometry_increment(prev_odom, cur_odom)
    n = len(poses)
    sd1, sdt, sd2 = noise_sds(rot1, trans, rot2, config)
    z = rng.standard_normal((n, 3))
    moved = abs(trans) > 0 or abs(rot1) > 0 or abs(rot2) > 0
    r1 = rot1 + sd1 * z[:, 0]
    tr = trans + sdt * z[:, 1]
    r2 = rot2 + sd2 * z[:, 2]
    out = apply_increment(poses, r1, tr, r2)
    if moved and (config.min_sd_xy > 0 or config.min_sd_theta > 0):
        e = rng.standard_normal((n, 3))
        out[:, 0] += config.min_sd_xy * e[:, 0]
        out[:, 1] += config.min_sd_xy * e[:, 1]
        out[:, 2] = wrap_angle(out[:, 2] + config.min_sd_theta * e[:, 2])
    return out


def motion_covariance(poses: np.ndarray, rot1: float, trans: float, rot2: float,
                      config: MotionConfig) -> np.ndarray:
    """World-frame covariances ``(N, 3, 3)`` of the poses reached by applying ``rot1, trans, rot2``
    from ``poses`` ``(N, 3)``: the alphas' noise on (rot1, trans, rot2) pushed through the motion
    model's Jacobian (first order), plus the floors ``min_sd_xy`` / ``min_sd_theta``."""
    p = np.asarray(poses, np.float64).reshape(-1, 3)
    sd1, sdt, sd2 = noise_sds(rot1, trans, rot2, config)
    v1, vt, v2 = sd1 ** 2, sdt ** 2, sd2 ** 2
    h = p[:, 2] + rot1
    c, s = np.cos(h), np.sin(h)
    n = len(p)
    J = np.zeros((n, 3, 3))
    J[:, 0, 0] = -trans * s
    J[:, 0, 1] = c
    J[:, 1, 0] = trans * c
    J[:, 1, 1] = s
    J[:, 2, 0] = 1.0
    J[:, 2, 2] = 1.0
    D = np.array([v1, vt, v2])
    cov = np.einsum("nij,j,nkj->nik", J, D, J)
    cov[:, 0, 0] += config.min_sd_xy ** 2
    cov[:, 1, 1] += config.min_sd_xy ** 2
    cov[:, 2, 2] += config.min_sd_theta ** 2
    return cov


def _relative(a, b):
    x0, y0, t0 = (float(v) for v in a)
    x1, y1, t1 = (float(v) for v in b)
    c, s = math.cos(t0), math.sin(t0)
    dx, dy = x1 - x0, y1 - y0
    return (c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(t1 - t0)))


@dataclass(frozen=True)
class WheelParams:
    """Wheel radius (m), wheel separation (m) and encoder ticks per wheel revolution."""

    wheel_radius: float
    track_width: float
    ticks_per_rev: float


class EncoderGyroOdometry:
    """Dead-reckoning odometry pose from encoder ticks and FOG yaw-rate samples."""

    def __init__(self, params: WheelParams, pose=(0.0, 0.0, 0.0), use_gyro: bool = True):
        self.params = params
        self.pose = np.array(pose, np.float64)
        self.use_gyro = use_gyro

    @property
    def metres_per_tick(self) -> float:
        p = self.params
        return 2.0 * math.pi * p.wheel_radius / p.ticks_per_rev

    def step(self, ticks, gyro, dt: float) -> np.ndarray:
        """Advance by one control step of length ``dt`` s: ``ticks`` = ``[left, right]`` since the
        last step, ``gyro`` = yaw-rate samples (rad/s) evenly spaced over the step. Returns the pose.

        The heading is integrated sample by sample, the position along the mid-sample headings:
        with ``Δθ_i = g_i dt / K`` and ``θ_i = θ + Σ_{j≤i} Δθ_j``, ``x += (s/K) Σ cos((θ_{i-1} + θ_i)/2)``
        (``s``: the mean wheel travel; without the gyro one sample of ``(r − l) / track``)."""
        t = np.asarray(ticks).reshape(2)
        mpt = self.metres_per_tick
        left, right = float(t[0]) * mpt, float(t[1]) * mpt
        g = np.asarray(gyro, np.float64).reshape(-1)
        if not (self.use_gyro and len(g)):
            g = np.array([(right - left) / self.params.track_width])
            dt = float(len(g))                 # the one sample is the whole heading change
        if len(g) <= _FAST_SAMPLES:
            self.pose = _integrate(self.pose, left, right, g, float(dt))
            return self.pose.copy()
        dth = g * (dt / len(g))
        k = len(dth)
        heading = np.empty(k + 1)
        heading[0] = self.pose[2] + 0.0
        heading[1:] = self.pose[2] + np.cumsum(dth)
        mid = 0.5 * (heading[:-1] + heading[1:])
        ds = 0.5 * (left + right) / k
        self.pose = np.array([self.pose[0] + ds * np.cos(mid).sum(),
                              self.pose[1] + ds * np.sin(mid).sum(),
                              float(wrap_angle(heading[-1]))])
        return self.pose.copy()


#: Gyro samples per step up to which :func:`_integrate` runs (its sums are numpy's up to 128 terms).
_FAST_SAMPLES = 128


@njit(cache=True, nogil=True)
def _sum_as_numpy(a):
    """``a.sum()`` for ``len(a) <= 128`` with numpy's floating-point result: sequential below 8
    terms, else numpy's pairwise base case (eight interleaved partial sums, combined in a tree,
    then the remainder)."""
    n = a.shape[0]
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r = a[:8].copy()
    i = 8
    while i < n - (n % 8):
        for j in range(8):
            r[j] += a[i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[i]
        i += 1
    return res


@njit(cache=True, nogil=True)
def _integrate(pose, left, right, g, dt):
    """:meth:`EncoderGyroOdometry.step`'s integration (its numpy path's operations in its order)."""
    k = g.shape[0]
    h = dt / k
    heading = np.empty(k + 1)
    heading[0] = pose[2] + 0.0
    acc = 0.0
    for i in range(k):
        acc += g[i] * h
        heading[i + 1] = pose[2] + acc
    mid = 0.5 * (heading[:-1] + heading[1:])
    ds = 0.5 * (left + right) / k
    th = (heading[k] + np.pi) % (2.0 * np.pi) - np.pi
    return np.array([pose[0] + ds * _sum_as_numpy(np.cos(mid)), pose[1] + ds * _sum_as_numpy(np.sin(mid)), th])
