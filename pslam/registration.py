"""Gymnasium registration of the ``PSlam/*`` environments (lazy string entry points)."""
from __future__ import annotations

from gymnasium.envs.registration import register, registry

_SIM = "pslam.sim.slam_env:PSlamEnv"
_EXPLORE = "pslam.tasks.explore_env:PSlamExploreEnv"
_GOAL = "pslam.tasks.goal_env:PSlamGoalEnv"

#: ``(id, entry point, world, max_episode_steps)`` of every registered environment; the
#: ``*-ExploreGoal-v0`` steps are goal choices (each up to ``macro_steps`` sim steps).
ENVIRONMENTS = (
    ("PSlam/Office-v0", _SIM, "office", 3000),
    ("PSlam/LCorridor-v0", _SIM, "l_corridor", 2000),
    ("PSlam/RandomOffice-v0", _SIM, "random", 3000),
    ("PSlam/Office-Explore-v0", _EXPLORE, "office", 3000),
    ("PSlam/LCorridor-Explore-v0", _EXPLORE, "l_corridor", 2000),
    ("PSlam/RandomOffice-Explore-v0", _EXPLORE, "random", 3000),
    ("PSlam/Office-ExploreGoal-v0", _GOAL, "office", 150),
    ("PSlam/LCorridor-ExploreGoal-v0", _GOAL, "l_corridor", 150),
    ("PSlam/RandomOffice-ExploreGoal-v0", _GOAL, "random", 150),
)


def register_envs() -> None:
    """Register every id of :data:`ENVIRONMENTS` that is not registered yet (idempotent)."""
    for env_id, entry_point, world, steps in ENVIRONMENTS:
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, kwargs={"world": world}, max_episode_steps=steps)
