"""Trajectory / map metrics; the dead-reckoning table of the data sets' README."""

import numpy as np
import pytest

from pslam.core.geometry import GridSpec
from pslam.eval.metrics import associate, ate, map_scores, rpe, trajectory_scores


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


@pytest.mark.parametrize("name,expect", [("intel", (9.24, 0.047, 2.28)),
                                         ("freiburg-079", (21.98, 0.044, 3.38))])
def test_dead_reckoning_matches_readme(name, expect, carmen_dir):
    from pslam.io.carmen import read_carmen
    from pslam.io.tum import read_tum
    log = read_carmen(carmen_dir / f"{name}-noisy.log.gz")
    ref = read_tum(carmen_dir / f"{name}-ref.tum")
    s = trajectory_scores(log.scan_timestamps(), log.scan_odometry(), ref.timestamps, ref.poses)
    assert (round(s.ate_m, 2), round(s.rpe_trans_m, 3), round(s.rpe_rot_deg, 2)) == expect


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
