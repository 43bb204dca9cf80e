"""Wall-line gaps: where two pieces of one straight wall leave an unobserved gap, the wall goes on.

A building's outer wall is seen in pieces — from each room along it, but not where the robot never
looked (the end of a corridor behind the robot's 180° lidar, the far side of a wing glimpsed
between posts). Registration and the network then happily continue the corridor or the room
through the gap and out of the building (``pslam reproduce office``, seed 0: 5.6 m² predicted
outside after 40 steps, 15 m² by the end). The prior every floor plan obeys: two collinear pieces
of wall with unknown space between them are one wall. This is the building-outline constraint of
the P-SLAM predictor's confinement (Chang et al., IEEE T-RO 2007, predict the structure *of the
building*): :func:`gap_barriers` returns those gaps as barrier cells, which
:func:`~pslam.agent.prediction.confinement.confine_to_space` treats as walls — a
prediction stays on the side of the gap its frontier is on.

Rule (cells of the prediction raster, coordinates ``x = col``, ``y = row`` as in
:mod:`pslam.agent.prediction.features`): two segments whose directions differ by at most
``angle_deg``, whose facing ends both lie within ``offset`` cells of the other segment's line, with
a gap of 1 to ``max_gap`` cells between those ends along the line and the longer of the two at
least ``min_wall`` cells (a short stub of wall seen across a corridor's mouth counts with the wall
it belongs to), bound a *gap*. Its cells that are not observed occupied (the straight line between
the two ends, one cell wide, 4-connected so that no 8-neighbour step crosses it) are a barrier
unless floor was observed across it (a free gap cell with free cells two cells away on both sides:
a door or a corridor's mouth someone looked through) — so only gaps nobody has seen through are
closed. (A gap cell alone may read free: the robot's own footprint at the start, a beam's first
cells.) The barrier also prunes what earlier calls predicted beyond it
(:meth:`~pslam.agent.prediction.hypothesis.HypothesisLayer.prune_beyond`).
"""
from __future__ import annotations

import math

import cv2
import numpy as np
from scipy.spatial import cKDTree

from pslam.agent.prediction.features import Lines


def gap_barriers(tri, lines: Lines, min_wall: float = 10.0, max_gap: float = 30.0, angle_deg: float = 3.0,
                 offset: float = 1.5) -> np.ndarray:
    """Bool raster (``tri``'s shape): the barrier cells of the unobserved gaps between collinear wall
    segments ``lines`` of tri-state map ``tri`` (module docstring); lengths in cells."""
    tri = np.asarray(tri)
    out = np.zeros(tri.shape, bool)
    for r, c in gap_cells(tri, lines, min_wall, max_gap, angle_deg, offset):
        out[r, c] = True
    return out


def gap_cells(tri, lines: Lines, min_wall: float = 10.0, max_gap: float = 30.0, angle_deg: float = 3.0,
              offset: float = 1.5) -> list[tuple[np.ndarray, np.ndarray]]:
    """The cells of :func:`gap_barriers`, one ``(rows, cols)`` pair per gap (its line cells not
    observed occupied; two gaps may share cells), without touching the rest of the raster: the
    candidate pairs are segments with end points within ``hypot(max_gap, offset)`` of each other
    (a k-d tree over the end points; every gap's facing ends are that close), so the cost grows
    with the segments near each other, not with their square."""
    tri = np.asarray(tri)
    if len(lines) < 2 or not (lines.length >= min_wall).any():
        return []
    p0, p1 = lines.p0, lines.p1
    n_lines = len(lines)
    ends = np.concatenate([p0, p1])
    near = cKDTree(ends).query_pairs(math.hypot(max_gap, offset), output_type="ndarray")
    if not len(near):
        return []
    i, j = near[:, 0] % n_lines, near[:, 1] % n_lines
    i, j = np.minimum(i, j), np.maximum(i, j)
    keep = i != j
    pair = np.unique(i[keep] * n_lines + j[keep])
    i, j = pair // n_lines, pair % n_lines
    d = (p1 - p0) / lines.length[:, None]
    n = np.stack([-d[:, 1], d[:, 0]], -1)
    cos_ij = np.abs(d[i, 0] * d[j, 0] + d[i, 1] * d[j, 1])
    ok = (cos_ij >= math.cos(math.radians(angle_deg))) & (np.maximum(lines.length[i], lines.length[j]) >= min_wall)
    i, j = i[ok], j[ok]
    # j's end points on i's line: offsets across it, positions along it (i spans [0, L_i])
    s0 = ((p0[j] - p0[i]) * d[i]).sum(1)
    s1 = ((p1[j] - p0[i]) * d[i]).sum(1)
    o0 = np.abs(((p0[j] - p0[i]) * n[i]).sum(1))
    o1 = np.abs(((p1[j] - p0[i]) * n[i]).sum(1))
    L = lines.length[i]
    lo, hi = np.minimum(s0, s1), np.maximum(s0, s1)
    after = lo - L                                  # j beyond i's p1 end
    before = -hi                                    # j before i's p0 end
    gap = np.where(after > 0, after, np.where(before > 0, before, -1.0))
    ok = (o0 <= offset) & (o1 <= offset) & (gap >= 1.0) & (gap <= max_gap)
    out = []
    for a, b, g_after in zip(i[ok], j[ok], (after > 0)[ok]):    # gaps (a few), not cells
        if g_after:                                 # i's p1 end faces j's nearer end
            ea = p1[a]
            eb = p0[b] if ((p0[b] - p0[a]) @ d[a]) < ((p1[b] - p0[a]) @ d[a]) else p1[b]
        else:
            ea = p0[a]
            eb = p1[b] if ((p1[b] - p0[a]) @ d[a]) > ((p0[b] - p0[a]) @ d[a]) else p0[b]
        r, c = _line_cells(ea, eb, tri.shape)
        if len(r) and not _seen_through(tri, r, c, n[a]):    # nobody saw through it: the wall goes on
            wall = tri[r, c] != 1
            if wall.any():
                out.append((r[wall], c[wall]))
    return out


def _line_cells(ea, eb, shape) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the 4-connected raster line from ``ea`` to ``eb`` ((x, y) cells; no
    8-neighbour step crosses it), drawn on a canvas of the line's bounding box, clipped to ``shape``."""
    lo = np.floor(np.minimum(ea, eb)).astype(int) - 1
    hi = np.ceil(np.maximum(ea, eb)).astype(int) + 2
    m = np.zeros((hi[1] - lo[1], hi[0] - lo[0]), np.uint8)
    cv2.line(m, tuple(int(v) for v in np.round((ea - lo) * 16)), tuple(int(v) for v in np.round((eb - lo) * 16)),
             1, 1, cv2.LINE_4, shift=4)
    r, c = np.nonzero(m)
    r, c = r + lo[1], c + lo[0]
    ok = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
    return r[ok], c[ok]


def _seen_through(tri, r, c, normal, reach: int = 2) -> bool:
    """Whether some free cell of the gap cells ``(r, c)`` has free cells ``reach`` cells away on both
    sides along ``normal`` (x, y): floor observed across the line, a seen opening."""
    free = tri[r, c] == 0
    r, c = r[free], c[free]
    if not len(r):
        return False
    H, W = tri.shape
    both = np.ones(len(r), bool)
    for sign in (1, -1):
        rr = np.clip(np.round(r + sign * reach * normal[1]).astype(int), 0, H - 1)
        cc = np.clip(np.round(c + sign * reach * normal[0]).astype(int), 0, W - 1)
        both &= tri[rr, cc] == 0
    return bool(both.any())
