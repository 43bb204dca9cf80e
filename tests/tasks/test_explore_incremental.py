"""The RBPF exploration env's incremental combined map and reward (issue 14): the same rewards
and info as the full recomputation, in a window that does not grow with the map."""
import cv2
import gymnasium as gym
import numpy as np
import pytest

import pslam  # noqa: F401  (registers the environments)
from pslam.core.tristate import downsample_tristate
from synthetic import hall_world

#: Recorded with the full recomputation every step (before the incremental bookkeeping): the office,
#: 4 particles, ``reset(seed=3)``, 200 steps of :func:`actions` (3). Per step the reward; every 25th
#: step and the last: coverage, coverage_observed, coverage_correct, explored_area_m2,
#: predicted_area_m2, cells_scored.
REWARDS = [5.4300000000000015, 3.300000000000001, 0.44000000000000006, 1.5000000000000002, 0.9400000000000001,
           0.7600000000000001, 0.22000000000000003, 0.14, 0.020000000000000004, 9.530000000000003, 0.5100000000000001,
           0.21000000000000005, 0.060000000000000005, 0.45000000000000007, 0.07000000000000002, 0.05,
           0.32000000000000006, 0.05, 0.39000000000000007, 0.48000000000000004, 0.28, 0.11000000000000004,
           0.42000000000000004, 0.2900000000000001, 0.25000000000000006, 0.11000000000000001, 0.3600000000000001,
           0.44000000000000006, 0.39, 6.590000000000002, 0.46000000000000013, 0.19, 0.29000000000000004,
           0.39000000000000007, 0.33000000000000007, 0.060000000000000005, 0.56, 0.20000000000000004,
           -0.6299999999999999, -0.82, -0.97, -0.95, -0.96, -0.94, -0.96, -1.01, -0.99, -0.96, -0.84, -1.03, -1.01,
           -1.0, -1.02, -1.01, -1.01, -1.0, -1.16, -0.98, -0.83, -1.0, -1.03, -1.02, -0.99, -0.99, -1.03, -0.99, -0.95,
           -0.99, -0.99, -1.01, -1.0, -1.02, -0.97, -1.03, -1.0, -0.97, -0.99, -0.96, -1.02, -0.95, -1.02, -0.77, -0.95,
           -0.9, -1.0, -1.03, -0.99, -0.86, -1.0, -0.96, -0.86, -0.9199999999999999, -1.01, -0.9199999999999999, -0.94,
           -0.96, -0.99, -0.99, -1.09, -0.98, -0.85, -1.01, -1.0, -0.97, -0.95, -0.98, -0.9400000000000001, -0.96,
           -0.99, -1.0, -1.0, -1.02, -1.0, -0.98, -1.02, -1.0, -0.99, -0.97, -0.83, -0.74, -0.72, -0.9199999999999999,
           -0.98, -0.99, -0.85, -0.94, -0.97, -0.94, 0.020000000000000004, 0.030000000000000006, 0.05000000000000001,
           0.05000000000000001, 0.030000000000000006, 0.05000000000000001, 0.060000000000000005, 0.04,
           0.04000000000000001, 0.020000000000000004, 0.020000000000000004, 0.010000000000000004, 0.05000000000000001,
           0.010000000000000004, 1.734723475976807e-18, -0.01, -0.01, -0.01, -0.01, 8.673617379884035e-18,
           0.07000000000000002, 0.060000000000000005, 0.04000000000000001, -0.059999999999999935, 0.07000000000000002,
           -0.94, -0.71, -0.86, -1.02, 0.5000000000000002, 1.4500000000000004, 2.630000000000001, -0.96,
           -0.5099999999999999, 0.2500000000000002, -0.6299999999999999, -0.9, -0.6599999999999999, -0.84,
           -0.6699999999999999, -0.59, -0.71, 0.049999999999999996, 0.17, 0.38000000000000006, 0.19, 0.9000000000000001,
           -0.020000000000000004, 0.010000000000000004, 0.060000000000000005, 0.010000000000000004,
           -0.09000000000000001, -0.06000000000000002, -0.019999999999999997, -0.01, -0.01, 0.2, 0.14000000000000004,
           -0.030000000000000006, 0.040000000000000015, 0.33, 0.6100000000000001, 0.25000000000000006,
           0.010000000000000004, -0.04000000000000001, -0.01, -0.030000000000000006, -0.01, -0.030000000000000006,
           -1.01, -1.03, -1.02]
FIELDS = [[0.1566333917549341, 0.14962279966471081, 0.1566333917549341, 42.17000000000001, 5.910000000000001, 0],
          [0.2354644517259773, 0.20471690924331326, 0.2354644517259773, 58.20000000000001, 12.680000000000003, 409],
          [0.2780614188828774, 0.2250628667225482, 0.2780614188828774, 64.52000000000001, 18.540000000000003, 480],
          [0.2804617846528995, 0.22753943458050752, 0.2804617846528995, 66.02000000000001, 18.320000000000004, 503],
          [0.2853006172369123, 0.23226396403261448, 0.28511011201706926, 67.46000000000001, 18.350000000000005, 504],
          [0.28895831745789835, 0.24171302293682848, 0.2887678122380553, 70.47000000000001, 12.670000000000002, 691],
          [0.2916634915796693, 0.244456298102568, 0.29147298635982627, 71.62000000000002, 12.640000000000002, 694],
          [0.334489065000381, 0.29890268993370417, 0.33342223576926006, 87.21000000000002, 9.670000000000002, 1306],
          [0.34104244456298105, 0.3056846757601158, 0.3384896746170845, 89.55000000000001, 9.560000000000002, 1347]]
KEYS = ("coverage", "coverage_observed", "coverage_correct", "explored_area_m2", "predicted_area_m2",
        "cells_scored")


def actions(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        a[0] = abs(a[0])
        out.append(a)
    return np.array(out)


def full_views(agent):
    """The best particle's coarse maps recomputed from scratch (the code before issue 14)."""
    grid = agent.rbpf.best_map
    observed, spec = downsample_tristate(grid.tri_state(), agent.config.prediction_factor, grid.spec)
    predicted = np.full(observed.shape, -1, np.int8)
    if agent.predictor is not None and agent._pred_spec == spec:
        view = agent.predictor.view(observed)
        unk = observed < 0
        predicted[unk] = view[unk]
    return observed, predicted


def full_s2(agent, observed):
    """S2's log p raster and active cells recomputed as before issue 14 (whole raster, every cell)."""
    c = agent.s2.config
    state = agent.predictor.layer.state
    applies = (observed < 0) & (state >= 0)
    walls = (state == 1) & applies
    d = cv2.distanceTransform((~walls).astype(np.uint8), cv2.DIST_L2, 5).astype(np.float64) * agent._spec.resolution
    log_p = np.log(c.z_hit * np.exp(-0.5 * (d / c.sigma) ** 2) + c.z_rand)
    log_p[~applies] = np.nan
    return log_p, int(applies.sum())


def test_rbpf_rewards_and_info_as_before():
    env = gym.make("PSlam/Office-Explore-v0", config={"particles": 4})
    env.reset(seed=3)
    agent = env.unwrapped.agent
    assert all(np.array_equal(a, b) for a, b in zip(agent.combined_live(), full_views(agent)))
    got, fields = [], []
    for k, a in enumerate(actions(3, 200)):
        _, r, _, _, info = env.step(a)
        got.append(r)
        if k % 25 == 0 or k == 199:
            fields.append([info[key] for key in KEYS])
            observed, predicted, _ = agent.combined_live()
            full_obs, full_pred = full_views(agent)
            assert np.array_equal(observed, full_obs) and np.array_equal(predicted, full_pred)
            if agent.predictor is not None:                   # S2, updated around the changed predictions
                log_p, active = full_s2(agent, full_obs)
                assert agent.s2.active_cells == active
                if active:
                    assert np.array_equal(agent.s2._log_p, log_p, equal_nan=True)
    assert got == REWARDS
    assert fields == FIELDS
    assert agent.rbpf.n_resamples > 0       # the episode crossed resamplings and changes of best particle


def touched(side: float, steps: int = 12) -> list[int]:
    env = gym.make("PSlam/Office-Explore-v0", world=hall_world(side), config={"particles": 2})
    env.reset(seed=0)
    out = []
    for a in actions(0, steps):
        env.step(a)
        out.append(env.unwrapped.cells_touched)
    env.close()
    return out


@pytest.mark.parametrize("side", [300.0])
def test_step_window_does_not_grow_with_the_map(side):
    small, large = touched(40.0), touched(side)
    cells = (side * 10) ** 2                                    # evaluation raster: 0.1 m cells
    assert max(large) <= 1.5 * max(small) + 1000
    assert max(large) < 0.01 * cells


def test_truth_kept_across_resets_of_a_fixed_world():
    env = gym.make("PSlam/Office-Explore-v0", config={"slam": "oracle", "prediction": False})
    env.reset(seed=0)
    u = env.unwrapped
    first = u.truth
    env.reset(seed=1)
    assert u.truth is first                                   # the cached raster, not a rebuilt one
    u._truth_cache = None
    env.reset(seed=2)
    assert np.array_equal(u.truth, first) and u.truth is not first


def test_reset_frees_the_previous_agent_without_the_cycle_collector():
    import gc

    from pslam.agent.agent import PSlamAgent

    env = gym.make("PSlam/Office-Explore-v0", config={"particles": 2, "predict_every": 3})
    env.reset(seed=0)
    gc.collect()
    gc.disable()
    try:
        for seed in (1, 2):
            for a in actions(seed, 6):
                env.step(a)
            env.reset(seed=seed)
            assert sum(type(o) is PSlamAgent for o in gc.get_objects()) == 1
    finally:
        gc.enable()
