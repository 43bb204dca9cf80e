"""End-to-end SLAM: synthetic world (beats dead reckoning, map matches), determinism, intel excerpt."""

import numpy as np
import pytest

from pslam.agent.slam.rbpf import RBPF, RBPFConfig
from pslam.core.geometry import Pose2D
from pslam.eval.metrics import map_scores, trajectory_scores
from synthetic import SegmentWorld, loop_route


def _synthetic_run(seed=0, n_steps=300):
    """True loop poses, drifting odometry (scale, heading bias, noise) and noisy scans."""
    rng = np.random.default_rng(seed)
    world = SegmentWorld.box_rooms()
    truth = loop_route(n_steps)
    angles = np.linspace(-np.pi * 3 / 4, np.pi * 3 / 4, 181)
    odo = [truth[0].copy()]
    for k in range(1, n_steps):
        d = Pose2D.from_array(truth[k - 1]).inverse().compose(Pose2D.from_array(truth[k])).as_array()
        d[0] = d[0] * 1.02 + rng.normal(0, 0.005)
        d[2] = d[2] + 0.004 + rng.normal(0, 0.004)     # heading bias: the drift SLAM must remove
        odo.append(Pose2D.from_array(odo[-1]).compose(Pose2D.from_array(d)).as_array())
    scans = [world.raycast(p, angles, 10.0) + rng.normal(0, 0.01, len(angles)) for p in truth]
    return world, truth, np.array(odo), angles, scans


def _run(odo, angles, scans, seed, n=10):
    slam = RBPF(RBPFConfig(n_particles=n), seed=seed)
    for k, (o, r) in enumerate(zip(odo, scans)):
        slam.process(o, np.minimum(r, 10.0), angles, 10.0, timestamp=float(k))
    return slam


def test_synthetic_slam_beats_dead_reckoning():
    world, truth, odo, angles, scans = _synthetic_run()
    slam = _run(odo, angles, scans, seed=1)
    ts, est = slam.trajectory()
    t = np.arange(len(truth), dtype=float)
    s = trajectory_scores(ts, est, t, truth)
    d = trajectory_scores(t, odo, t, truth)
    assert d.ate_m > 0.5
    assert s.ate_m < d.ate_m / 5 and s.ate_m < 0.1
    assert s.rpe_rot_deg < d.rpe_rot_deg / 3
    gt, gspec = world.occupancy_raster(0.05)
    m = map_scores(slam.best_map.occupied(), slam.best_map.spec, gt, gspec, tolerance_cells=1)
    assert m.precision > 0.8 and m.recall > 0.6


def test_same_seed_same_trajectory():
    _, truth, odo, angles, scans = _synthetic_run(n_steps=60)
    a = _run(odo, angles, scans, seed=3, n=5)
    b = _run(odo, angles, scans, seed=3, n=5)
    c = _run(odo, angles, scans, seed=4, n=5)
    assert np.array_equal(a.trajectory()[1], b.trajectory()[1])
    assert np.array_equal(a.best_map.log_odds(), b.best_map.log_odds())
    assert not np.array_equal(a.trajectory()[1], c.trajectory()[1])


def test_resampling_shares_maps():
    """Resampled duplicates share their parent's tiles; dead particles' tiles are freed."""
    _, truth, odo, angles, scans = _synthetic_run(n_steps=40)
    slam = _run(odo, angles, scans, seed=0, n=20)
    per_map = slam.best_map.tile_ids().size
    assert slam.store.tiles_in_use > 5 * per_map       # the particles' maps have diverged
    w = np.zeros(20)
    w[7] = 1.0
    keep = slam.grids[7].log_odds()
    slam._resample(w)
    assert slam.store.tiles_in_use == slam.grids[0].tile_ids().size == per_map
    assert all(np.array_equal(g.log_odds(), keep) for g in slam.grids[::5])
    assert np.allclose(slam.poses, slam.poses[0])


@pytest.mark.slow
def test_intel_excerpt_bounded_error(carmen_dir):
    """First 250 scans of intel-noisy, 30 particles (measured with seed 0: ATE 0.095 m, RPE 0.020 m /
    0.36 deg; dead reckoning: ATE ~6 m, RPE 0.04 m / 2.2 deg)."""
    from pslam.eval.runs import run_log
    from pslam.io.carmen import read_carmen
    from pslam.io.tum import read_tum
    log = read_carmen(carmen_dir / "intel-noisy.log.gz", max_scans=250)
    ref = read_tum(carmen_dir / "intel-ref.tum")
    r = run_log(log, RBPFConfig(n_particles=30), seed=0)
    s = trajectory_scores(r.timestamps, r.poses, ref.timestamps, ref.poses)
    assert s.pairs == 250
    assert s.ate_m < 0.25
    assert s.rpe_trans_m < 0.03
    assert s.rpe_rot_deg < 0.6


def test_trajectory_tree_compaction_keeps_paths():
    _, truth, odo, angles, scans = _synthetic_run(n_steps=40)
    slam = _run(odo, angles, scans, seed=0, n=8)
    before = [slam.trajectory(i)[1] for i in range(8)]
    n_nodes = slam.tree.n
    slam.nodes = slam.tree.compact(slam.nodes)
    assert slam.tree.n < n_nodes
    for i in range(8):
        assert np.array_equal(slam.trajectory(i)[1], before[i])
    assert len(slam.trajectory()[0]) == 40


def test_heading_bias_estimate_tracks_odometry_drift():
    """The synthetic odometry turns 0.004 rad too far per step (1 s): with ``heading_bias_tau_s``
    the filter learns that rate and stays as accurate; without it the estimate stays 0."""
    _, truth, odo, angles, scans = _synthetic_run(n_steps=200)
    slam = RBPF(RBPFConfig(n_particles=10, heading_bias_tau_s=20.0), seed=1)
    for k, (o, r) in enumerate(zip(odo, scans)):
        slam.process(o, np.minimum(r, 10.0), angles, 10.0, timestamp=float(k))
    assert 0.002 < slam.heading_bias < 0.006
    ts, est = slam.trajectory()
    assert trajectory_scores(ts, est, np.arange(len(truth), dtype=float), truth).ate_m < 0.1
    assert _run(odo[:20], angles, scans[:20], seed=1).heading_bias == 0.0
    with pytest.raises(ValueError):
        RBPFConfig(heading_bias_tau_s=-1.0)
