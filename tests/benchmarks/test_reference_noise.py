"""The helpers of benchmarks/reference_noise.py, which back the claim about the references' own error."""
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from synthetic import SegmentWorld

_path = Path(__file__).resolve().parents[2] / "benchmarks" / "reference_noise.py"
_spec = importlib.util.spec_from_file_location("reference_noise", _path)
rn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rn)


def _points(world, pose, angles):
    r = world.raycast(pose, angles, 20.0)
    ok = r < 20.0
    return np.stack([r[ok] * np.cos(angles[ok]), r[ok] * np.sin(angles[ok])], axis=1)


def test_icp_recovers_the_relative_pose_of_two_scans():
    world = SegmentWorld.box_rooms()
    angles = np.linspace(-math.pi / 2, math.pi / 2, 361)
    a, b = np.array([3.0, 4.0, 0.2]), np.array([3.25, 4.1, 0.26])
    c, s = math.cos(a[2]), math.sin(a[2])
    d = b[:2] - a[:2]
    truth = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], b[2] - a[2]])
    x = rn.icp(_points(world, a, angles), _points(world, b, angles), np.zeros(3))
    assert np.hypot(*(x[:2] - truth[:2])) < 0.002
    assert abs(x[2] - truth[2]) < math.radians(0.05)


def test_three_cornered_hat_recovers_independent_error_levels():
    rng = np.random.default_rng(0)
    e = rng.standard_normal((3, 20000)) * np.array([[1.0], [2.0], [3.0]])
    own = rn.three_cornered_hat((e[0] - e[1]).std(), (e[0] - e[2]).std(), (e[1] - e[2]).std())
    got = np.sqrt([own["reference"], own["estimate"], own["icp"]])
    assert got == pytest.approx([1.0, 2.0, 3.0], rel=0.08)


def test_error_free_estimate_rpe_matches_the_closed_forms():
    t, r = rn.perfect_estimate_rpe(0.01, 0.01, math.radians(0.5))
    assert t == pytest.approx(0.01 * math.sqrt(math.pi / 2), rel=0.01)      # Rayleigh mean
    assert r == pytest.approx(0.5 * math.sqrt(2 / math.pi), rel=1e-9)


def test_stationary_intervals_come_from_the_raw_odometry_of_a_corrected_log(tmp_path):
    ranges = " ".join(["2.0"] * 180)

    def flaser(x, y, th, ts):
        return f"FLASER 180 {ranges} {x} {y} {th} {x} {y} {th} {ts} host {ts}"

    lines = [
        flaser(0.0, 0.0, 0.0, 1.0), "ODOM 0.0 0.0 0.0 0 0 0 0 host 0",
        "ODOM 0.0005 0.0 0.0 0 0 0 2.0 host 2.0",          # raw odometry: standing still
        flaser(0.012, -0.01, 0.01, 2.0), "ODOM 0.012 -0.01 0.01 0 0 0 0 host 0",   # the correction jitters
        "ODOM 0.112 -0.01 0.01 0 0 0 3.0 host 3.0",          # raw odometry: 10 cm forward
        flaser(0.11, -0.01, 0.01, 3.0),
    ]
    p = tmp_path / "tiny-corrected.log"
    p.write_text("\n".join(lines) + "\n")
    assert rn.stationary(p).tolist() == [True, False]
