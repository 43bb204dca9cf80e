"""pslam: a Gymnasium 2-D indoor simulator and a P-SLAM agent that predicts unexplored structure.

``import pslam`` registers the Gymnasium environments (entry points are strings, so importing
``pslam`` loads neither the simulator nor the agent):

| id | world | max_episode_steps |
|---|---|---|
| ``PSlam/Office-v0`` | the P-SLAM paper's office (``office``) | 3000 (300 s) |
| ``PSlam/LCorridor-v0`` | the Pioneer 3-DX L-corridor (``l_corridor``) | 2000 |
| ``PSlam/RandomOffice-v0`` | a new generated floor each reset | 3000 |
| ``PSlam/Office-Explore-v0`` | office, P-SLAM agent inside, map-accuracy reward | 3000 |
| ``PSlam/LCorridor-Explore-v0`` | L-corridor, P-SLAM agent inside | 2000 |
| ``PSlam/RandomOffice-Explore-v0`` | generated floors, P-SLAM agent inside | 3000 |
| ``PSlam/Office-ExploreGoal-v0`` | office; one step = a goal among K candidates, driven there | 150 goals |
| ``PSlam/LCorridor-ExploreGoal-v0`` | L-corridor, goal selection | 150 goals |
| ``PSlam/RandomOffice-ExploreGoal-v0`` | generated floors, goal selection | 150 goals |

Layers, each importing only those below it (checked by import-linter in CI, see pyproject.toml):

* ``pslam.cli``: the ``pslam`` command line (argument parsing and printing);
* ``pslam.learning``: training and evaluating goal-selection policies (the ``rl`` extra);
* ``pslam.tasks``: the exploration and goal-selection environments, built on simulator + agent + evaluation;
* ``pslam.eval``: runs, episodes, trajectory and map metrics, hit rates, figures;
* ``pslam.agent`` (``slam``, ``prediction``, ``navigation``, the agent) and ``pslam.sim``
  (worlds, physics, sensors, the ``PSlam/*-v0`` environments): independent of each other;
* ``pslam.io``: file formats (ROS map_server maps, CARMEN logs, TUM trajectories);
* ``pslam.core``: frames, ``Pose2D``, ``GridSpec``, angle wrapping, the tri-state raster.

Reference: Y.-H. Chang, K. Lee, Y.-C. Lu, H. Hu, "P-SLAM: Simultaneous Localization and Mapping
With Environmental-Structure Prediction", IEEE Transactions on Robotics 23(2), 2007.
"""
from pslam.registration import register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["__version__", "register_envs"]
