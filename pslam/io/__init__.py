"""File formats: ROS map_server maps, CARMEN logs, TUM trajectories (depends on ``pslam.core`` only)."""
