"""The base layer every other package shares: frames, poses, grids, the tri-state raster.

Depends on numpy only. See :mod:`pslam.core.geometry` for the frame conventions and
:mod:`pslam.core.tristate` for the occupied / free / unknown raster.
"""
from pslam.core.geometry import GridSpec, Pose2D, point_segment_distance, wrap_angle
from pslam.core.tristate import FREE, OCCUPIED, UNKNOWN, check_tristate

__all__ = ["GridSpec", "Pose2D", "point_segment_distance", "wrap_angle",
           "FREE", "OCCUPIED", "UNKNOWN", "check_tristate"]
