"""Resource limits up front: a run or env whose maps cannot fit in memory is refused at once, with
the option to change, instead of swapping or being killed later."""
import time
from dataclasses import replace
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import pslam  # noqa: F401  (registers the environments)
from pslam.agent.slam.map_memory import check_map_memory, map_memory_bytes
from pslam.agent.slam.rbpf import RBPFConfig
from pslam.core import resources
from pslam.core.resources import ResourceLimitError, available_memory_bytes, require_memory
from pslam.eval.runs import run_log, run_sim
from pslam.sim.world.loading import load_world
from pslam.sim.world.world import Wall, World

GIB = 1 << 30


@pytest.fixture
def machine_16gib(monkeypatch):
    """Pretend the machine has 16 GiB available, so that the limits do not depend on the host."""
    monkeypatch.setattr(resources, "available_memory_bytes", lambda: 16 * GIB)


def test_available_memory_is_known_on_linux():
    avail = available_memory_bytes()
    assert avail is not None and avail > 64 * (1 << 20)


def test_require_memory_names_the_option():
    require_memory(1 * GIB, "a small map", "--resolution", available=16 * GIB)
    msg = r"a big map needs about 67\.0 GiB .* 16\.0 GiB .* change --resolution"
    with pytest.raises(ResourceLimitError, match=msg):
        require_memory(67 * GIB, "a big map", "--resolution", available=16 * GIB)
    assert issubclass(ResourceLimitError, ValueError)


def test_map_estimate_scales_with_area_and_particles():
    base = map_memory_bytes(33.0, 22.0, 0.05, 30)
    assert 10e6 < base < 200e6                                     # the office: tens of MB
    assert map_memory_bytes(33.0, 22.0, 0.025, 30) > 3 * base        # 4x the cells
    assert map_memory_bytes(33.0, 22.0, 0.05, 100_000) > 50 * GIB    # each particle's own scan tiles
    with pytest.raises(ResourceLimitError, match="--particles"):
        check_map_memory((0, 0, 33, 22), 0.05, 100_000, "--particles", available=16 * GIB)


def _fake_log(n=50):
    """Scans along a 30 m straight line (a wall 4 m ahead), with the fields ``run_log`` reads."""
    angles = np.radians(np.arange(-90.0, 90.5, 1.0))
    return SimpleNamespace(scans=[SimpleNamespace(pose=np.array([0.6 * i, 0.0, 0.0]), max_range=81.9,
                                                  ranges=4.0 / np.maximum(np.cos(angles), 0.05), angles=angles,
                                                  angle_min=-np.pi / 2, angle_increment=np.radians(1.0),
                                                  timestamp=0.1 * i) for i in range(n)])


def test_log_run_at_1e4_m_resolution_is_refused_before_it_starts(machine_16gib):
    config = RBPFConfig()
    config = replace(config, grid=replace(config.grid, resolution=1e-4))
    t0 = time.perf_counter()
    with pytest.raises(ResourceLimitError, match=r"0\.0001 m map .* change --resolution or --particles"):
        run_log(_fake_log(), config)
    assert time.perf_counter() - t0 < 2.0


def test_log_run_with_100000_particles_is_refused(machine_16gib):
    with pytest.raises(ResourceLimitError, match=r"100000 particles .* --particles"):
        run_log(_fake_log(), RBPFConfig(n_particles=100_000))


def test_log_odometry_jump_does_not_inflate_the_estimate(machine_16gib):
    log = _fake_log(3)
    log.scans[2].pose = np.array([1e6, 1e6, 0.0])      # a kidnapping: the filter does not follow it
    config = RBPFConfig()
    with pytest.raises(ResourceLimitError):           # refused only when the real extent is too big
        run_log(log, replace(config, grid=replace(config.grid, resolution=1e-4)))
    with pytest.warns(RuntimeWarning, match="kidnapping"):
        run_log(log, replace(config, n_particles=2))


def test_sim_run_at_1e4_m_resolution_is_refused(machine_16gib):
    config = RBPFConfig()
    with pytest.raises(ResourceLimitError, match="--resolution"):
        run_sim("office", replace(config, grid=replace(config.grid, resolution=1e-4)))


def _square_world(side: float) -> World:
    office = load_world("office")
    hall = Wall(np.array([[-0.5, -0.5], [side - 0.5, -0.5], [side - 0.5, side - 0.5], [-0.5, side - 0.5]]),
                closed=True)
    return World("hall", (-1.0, -1.0, side, side), [*office.walls, hall], dict(office.poses))


def test_10_km_world_is_refused_naming_the_option(machine_16gib):
    t0 = time.perf_counter()
    with pytest.raises(ResourceLimitError, match=r"coverage_resolution"):
        gym.make("PSlam/Office-Explore-v0", world=_square_world(10_000.0))
    with pytest.raises(ResourceLimitError, match=r"coverage_resolution"):
        gym.make("PSlam/Office-v0", world=_square_world(10_000.0))
    assert time.perf_counter() - t0 < 5.0


def test_explore_env_with_100000_particles_is_refused_at_make(machine_16gib):
    with pytest.raises(ResourceLimitError, match=r'config\["particles"\]'):
        gym.make("PSlam/Office-Explore-v0", config={"particles": 100_000})
