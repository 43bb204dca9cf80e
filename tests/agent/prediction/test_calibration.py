"""Online threshold calibration of the learned predictor (pslam.agent.prediction.calibration)."""

import numpy as np
import pytest

from pslam.agent.prediction.calibration import ThresholdCalibrator
from pslam.agent.prediction.predictor import PredictorConfig


def _scored_strip(cal, rng, n=4000, shape=(100, 100)):
    """Record ``n`` unknown cells with probabilities uniform in [0.5, 1); return the observed map in
    which a cell of probability p is free with chance ``p`` (so a threshold τ is right on
    (1 + τ) / 2 of its cells), and the probabilities."""
    p = np.full(shape, np.nan, np.float32)
    flat = rng.choice(shape[0] * shape[1], n, replace=False)
    p.reshape(-1)[flat] = rng.uniform(0.5, 1.0, n)
    unknown = ~np.isnan(p)
    cal.record((0, 0, *shape), np.nan_to_num(p), unknown)
    obs = np.full(shape, -1, np.int8)
    free = rng.uniform(size=n) < p.reshape(-1)[flat]
    obs.reshape(-1)[flat] = np.where(free, 0, 1)
    return obs, p


def _settle(cal, obs):
    """Observe ``obs`` and, one call later (``settle=1``), take the outcomes."""
    cal.observe(obs)
    cal.observe(obs)


def test_the_threshold_is_the_lowest_that_was_right_often_enough():
    rng = np.random.default_rng(0)
    cal = ThresholdCalibrator((100, 100), value=0, target=0.9, floor=0.5, min_support=500, settle=1, z=0.0)
    obs, _ = _scored_strip(cal, rng)
    assert cal.threshold() == float("inf")              # nothing observed yet: abstain
    _settle(cal, obs)
    tau = cal.threshold()
    assert 0.76 <= tau <= 0.84                           # (1 + τ) / 2 = 0.9 at τ = 0.8
    prec, n = cal.precision_at(tau)
    assert prec >= 0.9 and n >= 500
    assert cal.precision_at(0.5)[0] < 0.8               # the validated τ would have been 75 % right here
    cal.z = 1.645                                        # the share must hold at the lower bound: higher τ
    assert tau < cal.threshold() < 0.9
    cal.cells_per_sample = 10.0                          # ... and higher still when cells come in bands
    assert cal.threshold() > tau + 0.04


def test_it_abstains_without_support_or_when_no_threshold_reaches_the_target():
    rng = np.random.default_rng(1)
    cal = ThresholdCalibrator((100, 100), value=0, target=0.9, floor=0.5, min_support=5000, settle=1)
    obs, _ = _scored_strip(cal, rng)
    _settle(cal, obs)
    assert cal.threshold() == float("inf")              # 4,000 cells < 5,000
    strict = ThresholdCalibrator((100, 100), value=0, target=0.999, floor=0.5, min_support=100, settle=1)
    obs, _ = _scored_strip(strict, rng)
    _settle(strict, obs)
    assert strict.threshold() == float("inf")


def test_the_floor_bounds_the_threshold_and_outcomes_are_of_the_calibrated_class():
    rng = np.random.default_rng(2)
    cal = ThresholdCalibrator((100, 100), value=0, target=0.6, floor=0.9, min_support=100, settle=1)
    obs, _ = _scored_strip(cal, rng)
    _settle(cal, obs)
    assert cal.threshold() == pytest.approx(0.9)        # 0.5 would do, the floor says 0.9
    occ = ThresholdCalibrator((100, 100), value=1, target=0.6, floor=0.0, min_support=100, settle=1)
    obs, p = _scored_strip(occ, rng)
    _settle(occ, obs)
    # the same scores, now of the occupied class: high scores were mostly free, so wrong
    assert occ.precision_at(0.9)[0] < 0.1 and occ.threshold() == float("inf")


def test_the_highest_score_while_unknown_counts_and_cells_unseen_too_long_are_forgotten():
    cal = ThresholdCalibrator((4, 4), value=0, target=0.5, floor=0.0, min_support=1, horizon=2, settle=1)
    unk = np.zeros((4, 4), bool)
    unk[0, 0] = True
    cal.record((0, 0, 4, 4), np.full((4, 4), 0.3), unk)
    cal.record((0, 0, 4, 4), np.full((4, 4), 0.7), unk)       # the same cell, scored higher later
    obs = np.full((4, 4), -1, np.int8)
    obs[0, 0] = 0
    _settle(cal, obs)
    assert cal.precision_at(0.7) == (1.0, 1) and cal.precision_at(0.71)[1] == 0
    unk[:] = False
    unk[3, 3] = True
    cal.record((0, 0, 4, 4), np.full((4, 4), 0.9), unk)       # cell (3, 3), then two more calls
    for r in (1, 2):
        unk[:] = False
        unk[r, r] = True
        cal.record((0, 0, 4, 4), np.full((4, 4), 0.9), unk)
    obs[1:, 1:] = np.eye(3, dtype=np.int8) - 1                # (1, 1), (2, 2), (3, 3) free
    _settle(cal, obs)
    assert cal.precision_at(0.9) == (1.0, 2)                 # (3, 3) waited past the horizon
    cal.record((0, 0, 4, 4), np.full((4, 4), 0.2), np.zeros((4, 4), bool))
    assert np.isnan(cal.best).all()


def test_outcomes_are_taken_settle_calls_after_first_seen():
    cal = ThresholdCalibrator((2, 2), value=0, target=0.5, min_support=1, settle=3)
    unk = np.zeros((2, 2), bool)
    unk[0, 0] = True
    cal.record((0, 0, 2, 2), np.full((2, 2), 0.8), unk)
    obs = np.full((2, 2), -1, np.int8)
    obs[0, 0] = 0                                       # first seen free ...
    cal.observe(obs)
    obs[0, 0] = 1                                       # ... then hit: a wall
    cal.observe(obs)
    cal.observe(obs)
    assert cal.precision_at(0.8)[1] == 0
    cal.observe(obs)
    assert cal.precision_at(0.8) == (0.0, 1)


def test_windows_off_the_raster_are_clipped():
    cal = ThresholdCalibrator((10, 10), value=0, target=0.5, min_support=1)
    cal.record((-5, 8, 10, 10), np.ones((10, 10)), np.ones((10, 10), bool))
    assert (~np.isnan(cal.best)).sum() == 5 * 2


@pytest.mark.parametrize("bad", [-0.1, 1.0])
def test_bad_targets_are_refused(bad):
    with pytest.raises(ValueError, match="learned_free_precision must be in"):
        PredictorConfig(learned_free_precision=bad)
    with pytest.raises(ValueError, match="target precision"):
        ThresholdCalibrator((2, 2), 0, bad if bad > 0 else 0.0)
