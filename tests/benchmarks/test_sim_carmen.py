"""benchmarks/sim_carmen.py: a simulated drive written as a CARMEN data set reads back with the
true poses, and its beams, read as FLASER's fixed geometry, land on the world's walls."""
import importlib.util
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

_path = Path(__file__).resolve().parents[2] / "benchmarks" / "sim_carmen.py"
_spec = importlib.util.spec_from_file_location("sim_carmen", _path)
sim_carmen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sim_carmen)
noise = sys.modules["odometry_noise"]                 # imported by sim_carmen from benchmarks/


def _distance_to_walls(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    a, b = segments[None, :, :2], segments[None, :, 2:]
    ab = b - a
    t = np.clip(((points[:, None] - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    return np.hypot(*(a + t[..., None] * ab - points[:, None]).transpose(2, 0, 1)).min(1)


def test_a_drive_reads_back_as_a_carmen_log_with_the_true_poses(tmp_path):
    from pslam.io.carmen import read_carmen
    from pslam.io.tum import read_tum, write_tum

    world = sim_carmen.make_world("l_corridor")
    odom, scans = sim_carmen.drive(world, spacing=1.0)
    src = sim_carmen.write_log(tmp_path / "l-corrected.log.gz", odom, scans, sim_carmen.RANGE_MAX)
    write_tum(tmp_path / "l-ref.tum", [t for t, _, _ in scans], np.array([p for _, p, _ in scans]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")                 # a clean log: no warning from the reader
        log = read_carmen(src)
    ref = read_tum(tmp_path / "l-ref.tum")
    assert len(log.scans) == len(scans) == len(ref.poses) > 20
    assert len(log.odometry) == len(odom)
    poses = np.array([s.pose for s in log.scans])
    np.testing.assert_allclose(poses, ref.poses, atol=1e-5)
    np.testing.assert_allclose([s.timestamp for s in log.scans], ref.timestamps, atol=1e-5)
    travel = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert travel.max() < 1.3                           # a scan every metre (and at the turn)

    segments = np.vstack([w.segments() for w in world.walls])
    for s in log.scans[::7]:
        ok = (s.ranges > 0) & (s.ranges < s.max_range)
        a = s.pose[2] + s.angle_min + s.angle_increment * np.arange(len(s.ranges))[ok]
        end = s.pose[:2] + s.ranges[ok, None] * np.c_[np.cos(a), np.sin(a)]
        d = _distance_to_walls(end, segments)
        assert np.percentile(d, 95) < 0.04              # 1 cm range noise; a 0.5 deg error would be 7 cm at 8 m


def test_the_ring_is_a_valid_building_of_nested_loops():
    world = sim_carmen.ring_world(3)
    route = world.routes["tour"]
    np.testing.assert_allclose(route[0], route[-1])              # back at the start
    ends, counts = np.unique(route.round(3), axis=0, return_counts=True)
    assert (counts >= 2).sum() >= 4                              # the junctions are passed twice
    assert sim_carmen.ring_world(3).walls[0].points.tolist() == world.walls[0].points.tolist()
    with pytest.raises(SystemExit, match="ring:S"):
        sim_carmen.make_world("nowhere")
    assert sim_carmen.parse_worlds("ring:0-2,office,gen:5") == ["ring:0", "ring:1", "ring:2", "office", "gen:5"]
    with pytest.raises(SystemExit, match="whole numbers"):
        sim_carmen.parse_worlds("ring:x")


@pytest.mark.slow
def test_the_back_end_closes_a_building_of_nested_loops(tmp_path):
    """ring:7 with the data sets' drift (seed 0): the filter alone leaves 0.23 m aligned ATE
    against the exact reference (docs/slam.md, "Simulated logs with an exact reference"), the back
    end closes both loops; the issue's target is 0.10 m."""
    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.eval.metrics import trajectory_scores
    from pslam.eval.runs import run_log
    from pslam.io.carmen import read_carmen

    odom, scans = sim_carmen.drive(sim_carmen.make_world("ring:7"), spacing=0.5)
    src = sim_carmen.write_log(tmp_path / "ring-corrected.log.gz", odom, scans, sim_carmen.RANGE_MAX)
    log = read_carmen(noise.write_noisy(src, tmp_path / "ring-noisy.log.gz", 0))
    r = run_log(log, RBPFConfig(n_particles=30), seed=0, backend="graph")
    truth = np.array([p for _, p, _ in scans])
    sc = trajectory_scores(r.timestamps, r.poses, np.array([t for t, _, _ in scans]), truth)
    assert sc.ate_aligned_m < 0.10
    assert r.extra["backend"]["loop_edges"] > 50
