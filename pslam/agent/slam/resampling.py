"""Particle weights in log space, effective sample size and low-variance resampling.

``Neff = 1 / sum_i w_i^2`` of the normalised weights (Liu 1996; the adaptive-resampling criterion
of GMapping, Grisetti et al., IEEE T-RO 2007). Systematic resampling (Probabilistic Robotics table
4.4, "low variance sampler") draws one uniform offset and N evenly spaced pointers, so particle
``i`` is copied ``floor(N w_i)`` or ``ceil(N w_i)`` times. Stratified resampling draws one
independent uniform per stratum ``[k/N, (k+1)/N)``.
Every draw comes from the ``numpy.random.Generator`` passed in.
"""
from __future__ import annotations

import numpy as np


def normalize_log_weights(log_w) -> np.ndarray:
    """Normalised linear weights from log weights (max-subtracted; all -inf → uniform)."""
    lw = np.asarray(log_w, np.float64)
    m = np.max(lw)
    if not np.isfinite(m):
        return np.full(len(lw), 1.0 / len(lw))
    w = np.exp(lw - m)
    return w / w.sum()


def effective_sample_size(weights) -> float:
    """``1 / sum w^2`` of normalised weights."""
    w = np.asarray(weights, np.float64)
    w = w / w.sum()
    return float(1.0 / np.sum(w * w))


def _pick(weights, pointers) -> np.ndarray:
    cdf = np.cumsum(np.asarray(weights, np.float64))
    cdf /= cdf[-1]
    cdf[-1] = 1.0  # guard against round-off
    return np.searchsorted(cdf, pointers, side="right").astype(np.int64)


def systematic_resample(weights, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Indices of the particles to keep (sorted), ``n`` (default ``len(weights)``) of them."""
    n = len(weights) if n is None else int(n)
    u = (rng.random() + np.arange(n)) / n
    return _pick(weights, u)


def stratified_resample(weights, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Indices of the particles to keep (sorted), one independent draw per stratum."""
    n = len(weights) if n is None else int(n)
    u = (rng.random(n) + np.arange(n)) / n
    return _pick(weights, u)


def multinomial_resample(weights, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    n = len(weights) if n is None else int(n)
    return np.sort(_pick(weights, rng.random(n)))


RESAMPLERS = {"systematic": systematic_resample, "stratified": stratified_resample,
              "multinomial": multinomial_resample}
