"""pslam_env: a 2-D indoor simulator with a Pioneer 3-DX-like robot, exposed as Gymnasium envs.

``import pslam_env`` registers:

| id | world | max_episode_steps |
|---|---|---|
| ``PSlam/Office-v0`` | ``worlds/office.yaml`` (the P-SLAM paper's office) | 3000 (300 s) |
| ``PSlam/LCorridor-v0`` | ``worlds/l_corridor.yaml`` (Pioneer 3-DX experiment) | 2000 |
| ``PSlam/RandomOffice-v0`` | a new generated floor each reset | 3000 |
| ``PSlam/Office-Explore-v0`` | office, P-SLAM agent inside, map-accuracy reward | 3000 |
| ``PSlam/LCorridor-Explore-v0`` | L-corridor, P-SLAM agent inside | 2000 |
| ``PSlam/RandomOffice-Explore-v0`` | generated floors, P-SLAM agent inside | 3000 |

Architecture: ``world/`` (world files, generator, ROS-map import), ``sim/`` (physics, robot,
sensors, coverage), ``envs/`` (the Gymnasium environments composed from them; the ``-Explore`` ones run the
``pslam_agent`` P-SLAM agent inside), ``render``.
"""
from gymnasium.envs.registration import register

from pslam_env.geometry import GridSpec, Pose2D

_ENTRY = "pslam_env.envs.slam_env:PSlamEnv"

register(id="PSlam/Office-v0", entry_point=_ENTRY, kwargs={"world": "office"}, max_episode_steps=3000)
register(id="PSlam/LCorridor-v0", entry_point=_ENTRY, kwargs={"world": "l_corridor"}, max_episode_steps=2000)
register(id="PSlam/RandomOffice-v0", entry_point=_ENTRY, kwargs={"world": "random"}, max_episode_steps=3000)

_EXPLORE = "pslam_env.envs.explore_env:PSlamExploreEnv"
register(id="PSlam/Office-Explore-v0", entry_point=_EXPLORE, kwargs={"world": "office"}, max_episode_steps=3000)
register(id="PSlam/LCorridor-Explore-v0", entry_point=_EXPLORE, kwargs={"world": "l_corridor"}, max_episode_steps=2000)
register(id="PSlam/RandomOffice-Explore-v0", entry_point=_EXPLORE, kwargs={"world": "random"}, max_episode_steps=3000)

__all__ = ["Pose2D", "GridSpec"]
