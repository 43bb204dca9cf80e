"""Environments shipped to worker processes (SubprocVecEnv, AsyncVectorEnv, Ray pickle them):
small when pickled, and a copy steps exactly like the original."""
import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import pslam  # noqa: F401  (registers the environments)
from pslam.agent.slam.occupancy_grid import GridConfig, MapStore

#: Largest pickle accepted for an exploration env (default particles, after reset and 50 steps).
MAX_PICKLE_BYTES = 50e6


def _same(a, b, where="") -> None:
    """Assert that two observation / info structures are equal (arrays exactly, NaN = NaN)."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=np.asarray(a).dtype.kind == "f"), where
    else:
        assert a == b or (a != a and b != b), f"{where}: {a!r} != {b!r}"


def _actions(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    a[:, 0] = np.abs(a[:, 0])                       # mostly forward: the robot travels
    return a


def _stepped_env(particles: int | None, steps: int):
    config = {} if particles is None else {"particles": particles}
    env = gym.make("PSlam/Office-Explore-v0", config=config)
    env.reset(seed=3)
    for a in _actions(steps, 0):
        env.step(a)
    return env


def _assert_steps_identically(env, clone, n: int) -> None:
    for i, a in enumerate(_actions(n, 1)):
        _same(env.step(a), clone.step(a), f"step {i}")


def test_tile_pool_pickles_only_the_tiles_in_use():
    store = MapStore(GridConfig(bounds=(0.0, 0.0, 30.0, 30.0)))
    grid = store.new_grid()
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    grid.integrate_scan((15.0, 15.0, 0.0), np.full(360, 6.0), angles, 80.0)
    other = grid.copy()
    other.integrate_scan((14.0, 15.0, 0.5), np.full(360, 5.0), angles, 80.0)
    blob = pickle.dumps((grid, other))
    assert len(blob) < 2 * store.memory_bytes() + 4 * grid.table.nbytes + 100_000
    g2, o2 = pickle.loads(blob)
    assert g2.store is o2.store and g2.store.tiles_in_use == store.tiles_in_use
    for a, b in ((grid, g2), (other, o2)):
        assert np.array_equal(a.log_odds(), b.log_odds())
        a.integrate_scan((16.0, 16.0, 0.2), np.full(360, 3.0), angles, 80.0)
        b.integrate_scan((16.0, 16.0, 0.2), np.full(360, 3.0), angles, 80.0)
        assert np.array_equal(a.log_odds(), b.log_odds())
        assert np.array_equal(a.likelihood_field(), b.likelihood_field())


def test_tile_pool_grows_with_the_map_not_a_fixed_worst_case():
    store = MapStore(GridConfig(bounds=(-500.0, -500.0, 500.0, 500.0)))   # a 1 km map
    grid = store.new_grid()
    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    for x in np.arange(0.0, 40.0, 2.0):
        grid.integrate_scan((x, 0.0, 0.0), np.full(181, 8.0), angles, 80.0)
    cap = len(store.refcount)
    assert store.tiles_in_use <= cap <= 4 * store.tiles_in_use + 4096
    assert cap * store.tile_bytes < 20e6


def test_explore_env_pickle_is_small():
    env = _stepped_env(None, 50)                  # default particles (30)
    blob = pickle.dumps(env)
    assert len(blob) < MAX_PICKLE_BYTES, f"{len(blob) / 1e6:.1f} MB"


def test_unpickled_and_deepcopied_explore_env_step_identically():
    env = _stepped_env(4, 20)
    clone = pickle.loads(pickle.dumps(env))
    twin = copy.deepcopy(env)
    for i, a in enumerate(_actions(30, 1)):
        out = env.step(a)
        _same(out, clone.step(a), f"pickled, step {i}")
        _same(out, twin.step(a), f"deepcopied, step {i}")


@pytest.mark.slow
def test_explore_env_default_particles_ships_and_steps_identically():
    env = _stepped_env(None, 50)
    blob = pickle.dumps(env)
    assert len(blob) < MAX_PICKLE_BYTES
    _assert_steps_identically(env, pickle.loads(blob), 100)


def test_goal_env_ships_and_steps_identically():
    env = gym.make("PSlam/Office-ExploreGoal-v0", config={"explore": {"particles": 3}, "macro_steps": 4,
                                                          "replan_every": 4})
    env.reset(seed=1)
    rng = np.random.default_rng(0)

    def act(e):
        return int(rng.choice(np.flatnonzero(e.unwrapped.action_masks())))

    for _ in range(2):
        env.step(act(env))
    blob = pickle.dumps(env)
    assert len(blob) < MAX_PICKLE_BYTES
    clone = pickle.loads(blob)
    for i in range(3):
        a = act(env)
        _same(env.step(a), clone.step(a), f"goal step {i}")
