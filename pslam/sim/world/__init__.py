"""Worlds: the world file format (``world``), the built-in world files (``data/``), the office
generator and ROS map_server import."""
