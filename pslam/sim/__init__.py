"""The simulator: worlds (``world``), pymunk physics and the Pioneer 3-DX (``robot``), encoders
and gyro (``sensors``), the exact lidar (``lidar``), coverage, rendering, scripted drivers and
the ``PSlam/*-v0`` Gymnasium environment (``slam_env``). Depends on ``pslam.core`` and
``pslam.io``, never on the agent.
"""
