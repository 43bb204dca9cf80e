"""Gymnasium registration of the ``PSlam/*`` environments (lazy string entry points)."""
from __future__ import annotations

from gymnasium.envs.registration import register, registry

_SIM = "pslam.sim.slam_env:PSlamEnv"
_EXPLORE = "pslam.tasks.explore_env:PSlamExploreEnv"

#: ``(id, entry point, world, max_episode_steps)`` of every registered environment.
ENVIRONMENTS = (
    ("PSlam/Office-v0", _SIM, "office", 3000),
    ("PSlam/LCorridor-v0", _SIM, "l_corridor", 2000),
    ("PSlam/RandomOffice-v0", _SIM, "random", 3000),
    ("PSlam/Office-Explore-v0", _EXPLORE, "office", 3000),
    ("PSlam/LCorridor-Explore-v0", _EXPLORE, "l_corridor", 2000),
    ("PSlam/RandomOffice-Explore-v0", _EXPLORE, "random", 3000),
)


def register_envs() -> None:
    """Register every id of :data:`ENVIRONMENTS` that is not registered yet (idempotent)."""
    for env_id, entry_point, world, steps in ENVIRONMENTS:
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, kwargs={"world": world}, max_episode_steps=steps)
