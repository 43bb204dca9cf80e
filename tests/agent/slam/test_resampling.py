"""Weights, Neff and resampling."""
import numpy as np
import pytest

from pslam.agent.slam.resampling import (
    effective_sample_size,
    normalize_log_weights,
    stratified_resample,
    systematic_resample,
)


def test_normalize_log_weights_and_neff():
    w = normalize_log_weights(np.log([1.0, 1.0, 2.0]) - 1000.0)   # far below exp's range
    assert w == pytest.approx([0.25, 0.25, 0.5])
    assert effective_sample_size(np.full(10, 0.1)) == pytest.approx(10.0)
    assert effective_sample_size([1.0, 0, 0, 0]) == pytest.approx(1.0)
    assert normalize_log_weights([-np.inf, -np.inf]) == pytest.approx([0.5, 0.5])


@pytest.mark.parametrize("seed", range(20))
def test_systematic_copy_counts_within_one_of_expectation(seed):
    rng = np.random.default_rng(seed)
    n = 50
    w = rng.gamma(0.3, size=n)
    w /= w.sum()
    idx = systematic_resample(w, rng)
    assert len(idx) == n and np.all(np.diff(idx) >= 0)
    counts = np.bincount(idx, minlength=n)
    assert np.all(np.abs(counts - n * w) < 1.0 + 1e-9)


def test_stratified_is_unbiased():
    rng = np.random.default_rng(1)
    w = np.array([0.5, 0.3, 0.15, 0.05])
    total = np.zeros(4)
    for _ in range(2000):
        total += np.bincount(stratified_resample(w, rng), minlength=4)
    assert total / total.sum() == pytest.approx(w, abs=0.01)


def test_same_seed_same_draws():
    w = np.random.default_rng(5).random(30)
    a = systematic_resample(w / w.sum(), np.random.default_rng(7))
    b = systematic_resample(w / w.sum(), np.random.default_rng(7))
    assert np.array_equal(a, b)
