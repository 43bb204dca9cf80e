"""Baseline ray casting with pymunk, for comparing :class:`pslam.sim.lidar.RayCaster` against an
independent implementation (tests and benchmarks only; the simulator never uses it).

One ``space.segment_query_first`` per beam against radius-0 static segments, in a Python loop:
orders of magnitude slower than the numba grid caster, but with pymunk's own geometry.
Import it as ``from pymunk_raycast import ...``: pytest puts ``tests/`` on ``sys.path``
(``pythonpath`` in pyproject), and the benchmarks insert that folder themselves.
"""
from __future__ import annotations

import math

import numpy as np
import pymunk


def pymunk_space_from_segments(segments) -> pymunk.Space:
    """A ``pymunk.Space`` with one static radius-0 ``Segment`` per row; ``shape.seg_index`` is the row."""
    space = pymunk.Space()
    shapes = []
    for i, (x1, y1, x2, y2) in enumerate(np.asarray(segments, float).reshape(-1, 4)):
        sh = pymunk.Segment(space.static_body, (x1, y1), (x2, y2), 0.0)
        sh.seg_index = i
        shapes.append(sh)
    space.add(*shapes)
    return space


def pymunk_reference_scan(space, origin_xy, angles_world, max_range: float) -> tuple[np.ndarray, np.ndarray]:
    """Baseline: one ``space.segment_query_first`` per beam (radius 0), Python loop.

    Returns ``(dist, seg_index)`` like :meth:`pslam.sim.lidar.RayCaster.cast` (``seg_index`` from
    ``shape.seg_index`` when the space was made by :func:`pymunk_space_from_segments`, else -2
    for a hit).
    """
    flt = pymunk.ShapeFilter()
    ox, oy = float(origin_xy[0]), float(origin_xy[1])
    ang = np.asarray(angles_world, float).reshape(-1)
    dist = np.full(ang.shape[0], np.inf)
    seg = np.full(ang.shape[0], -1, np.int32)
    for b, a in enumerate(ang):
        end = (ox + max_range * math.cos(a), oy + max_range * math.sin(a))
        q = space.segment_query_first((ox, oy), end, 0.0, flt)
        if q is not None:
            dist[b] = q.alpha * max_range
            seg[b] = getattr(q.shape, "seg_index", -2)
    return dist, seg
