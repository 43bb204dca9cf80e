"""Trajectory / map metrics; the dead-reckoning table of the data sets' README."""

import numpy as np
import pytest

from pslam.core.geometry import GridSpec
from pslam.eval.metrics import (
    align_rigid_2d,
    associate,
    ate,
    ate_aligned,
    map_scores,
    match_poses,
    rpe,
    trajectory_scores,
)


def test_ate_rpe_on_known_errors():
    ref = np.stack([np.arange(11) * 0.5, np.zeros(11), np.zeros(11)], 1)   # 5 m straight
    est = ref.copy()
    est[:, 1] += 0.1                                   # constant offset: ATE 0.1, RPE 0
    assert ate(est, ref) == pytest.approx(0.1)
    t, r, n = rpe(est, ref)
    assert t == pytest.approx(0.0, abs=1e-12) and r == pytest.approx(0.0) and n == 9
    est2 = ref.copy()
    est2[:, 0] *= 1.01                                 # 1 % scale error: 1 cm per metre
    t, r, _ = rpe(est2, ref)
    assert t == pytest.approx(0.01) and r == pytest.approx(0.0)


def test_association_drops_out_of_order_and_unmatched():
    t_ref = np.array([0.0, 1.0, 3.0, 2.0, 4.0, 5.0])   # 3.0 / 2.0 are out of order
    t_est = np.array([0.0, 1.0, 2.0, 3.0, 4.001, 7.0])
    ie, ir = associate(t_est, t_ref, max_dt=0.02)
    assert list(ir) == [0, 1, 4]
    assert list(ie) == [0, 1, 4]


def test_map_scores():
    spec = GridSpec(0.1, 0.0, 0.0, 20, 20)
    gt = np.zeros(spec.shape, bool)
    gt[5, 2:18] = True
    est = np.zeros(spec.shape, bool)
    est[5, 2:10] = True
    est[6, 10:18] = True                               # off by one cell
    m = map_scores(est, spec, gt, spec)
    assert m.precision == pytest.approx(0.5) and m.recall == pytest.approx(0.5)
    assert m.iou == pytest.approx(8 / 24)
    m1 = map_scores(est, spec, gt, spec, tolerance_cells=1)
    assert m1.precision == 1.0 and m1.recall == 1.0 and m1.iou == 1.0
    fine = GridSpec(0.05, 0.0, 0.0, 40, 40)            # estimate on a finer grid
    est_f = np.zeros(fine.shape, bool)
    est_f[11, 4:36] = True
    assert map_scores(est_f, fine, gt, spec).iou == 1.0


# the data sets' README dead-reckoning table: ATE, ATE aligned, RPE translation, RPE rotation
README_DEAD_RECKONING = {"intel": (9.24, 6.79, 0.047, 2.28), "freiburg-079": (21.98, 8.41, 0.044, 3.38),
                         "infinite-corridor": (184.5, 49.3, 0.016, 0.99), "edmonton": (39.97, 15.39, 0.032, 1.88),
                         "belgioioso": (7.35, 3.10, 0.044, 2.33)}


@pytest.mark.parametrize("name", sorted(README_DEAD_RECKONING))
def test_dead_reckoning_matches_readme(name, carmen_dir):
    """All five logs, two of them (infinite-corridor, belgioioso) without usable time stamps: matched by order."""
    from pslam.io.carmen import read_carmen
    from pslam.io.tum import read_tum
    log = read_carmen(carmen_dir / f"{name}-noisy.log.gz")
    ref = read_tum(carmen_dir / f"{name}-ref.tum")
    s = trajectory_scores(log.scan_timestamps(), log.scan_odometry(), ref.timestamps, ref.poses)
    ate_, aligned, rpe_t, rpe_r = README_DEAD_RECKONING[name]
    assert s.matching == ("order" if name in ("infinite-corridor", "belgioioso") else "time")
    assert s.ate_m == pytest.approx(ate_, abs=0.006 if ate_ < 100 else 0.06)
    assert s.ate_aligned_m == pytest.approx(aligned, abs=0.006 if aligned < 40 else 0.06)
    assert round(s.rpe_trans_m, 3) == rpe_t and round(s.rpe_rot_deg, 2) == rpe_r


def test_aligned_ate_of_a_rotated_noisy_copy_matches_the_closed_form():
    """A rigidly moved copy with white noise of sd s per axis: aligned ATE -> sqrt(2) s (up to the
    3 fitted parameters), unaligned ATE = the displacement's RMS."""
    rng = np.random.default_rng(0)
    n, sd = 4000, 0.05
    ref = np.c_[rng.uniform(-20, 20, (n, 2)), np.zeros(n)]
    th, t = 0.7, np.array([3.0, -2.0])
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    est = ref.copy()
    est[:, :2] = ref[:, :2] @ rot.T + t + rng.normal(0, sd, (n, 2))
    r_hat, t_hat = align_rigid_2d(est, ref)
    assert np.allclose(r_hat, rot.T, atol=1e-3)                       # the inverse motion
    assert ate_aligned(est, ref) == pytest.approx(np.sqrt(2 * (n - 1.5) / n) * sd, rel=0.03)
    noiseless = ref[:, :2] @ rot.T + t
    assert ate_aligned(noiseless, ref) < 1e-9
    assert ate(noiseless, ref) == pytest.approx(np.sqrt(np.mean(np.sum((noiseless - ref[:, :2]) ** 2, 1))))
    mirrored = ref[:, :2] * [1, -1]                                   # never "aligned" by a reflection
    assert ate_aligned(mirrored, ref) > 1.0


def test_constant_or_backwards_clocks_are_matched_by_order():
    t_const = np.full(6, 1018930000.0)
    assert match_poses(t_const, t_const)[2] == "order"
    t_back = -np.arange(6) * 0.4                                      # infinite-corridor's clock
    ie, ir, how = match_poses(t_back[:4], t_back)                     # a run over the first 4 scans
    assert how == "order" and list(ie) == list(ir) == [0, 1, 2, 3]
    t = np.arange(6.0)
    assert match_poses(t, t)[2] == "time"
    with pytest.raises(ValueError, match="at most as many"):
        match_poses(t_const, t_const[:3])
    ref = np.c_[np.arange(6) * 0.5, np.zeros(6), np.zeros(6)]
    s = trajectory_scores(t_const, ref + [0, 0.1, 0], t_const, ref)
    assert s.matching == "order" and s.ate_m == pytest.approx(0.1) and s.ate_aligned_m < 1e-9


def test_cell_count_helpers():
    from pslam.eval.metrics import fraction, precision_counts, prf_counts, prf_masks

    assert fraction(1, 4) == 0.25 and np.isnan(fraction(0, 0))
    assert precision_counts(4, 3) == {"cells": 4, "correct": 3, "precision": 0.75}
    s = prf_counts(3, 1, 2)
    assert (s["precision"], s["recall"], s["iou"]) == (0.75, 0.6, 0.5)
    assert all(np.isnan(prf_counts(0, 0, 0)[k]) for k in ("precision", "recall", "iou"))
    pred = np.array([1, 1, 1, 0, 0, 0], bool)
    truth = np.array([1, 1, 0, 1, 1, 0], bool)
    domain = np.array([1, 1, 1, 1, 0, 1], bool)          # the last true cell could not have been predicted
    assert prf_masks(pred, truth, domain) == {**prf_counts(2, 1, 1)}
