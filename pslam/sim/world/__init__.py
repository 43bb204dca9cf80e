"""Worlds: the world file format (``world``, ``writer``), finding and loading worlds (``loading``),
ROS map_server import (``rosmap_import``), building layouts (``layout``), the procedural office
generator (``office_generator``), scripted routes (``tours``) and the built-in worlds (``builtin``,
their files in ``data/``)."""
