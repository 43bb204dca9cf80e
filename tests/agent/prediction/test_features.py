"""Features: a synthetic room raster gives its walls as lines and its corners."""
import math

import cv2
import numpy as np
import pytest

from pslam.agent.prediction.feature_kernels import box_pairs
from pslam.agent.prediction.features import (
    FeatureParams,
    Lines,
    cells_to_world,
    extract_corners,
    extract_features,
    extract_lines,
)
from pslam.core.geometry import GridSpec


def _draw(segments, shape, pose=(0.0, 0.0, 0.0)):
    """Rasterise segments (cell coordinates, x = col, y = row) after the rigid motion ``pose``."""
    th, x0, y0 = pose
    c, s = math.cos(th), math.sin(th)
    img = np.zeros(shape, np.uint8)
    for (ax, ay), (bx, by) in segments:
        pa = (x0 + c * ax - s * ay, y0 + s * ax + c * ay)
        pb = (x0 + c * bx - s * by, y0 + s * bx + c * by)
        cv2.line(img, tuple(int(round(v * 16)) for v in pa), tuple(int(round(v * 16)) for v in pb), 1, 1,
                 cv2.LINE_8, shift=4)
    return img.astype(bool)


ROOM = [((0, 0), (40, 0)), ((40, 0), (40, 50)), ((40, 50), (0, 50)), ((0, 50), (0, 30)), ((0, 20), (0, 0))]


def _match(lines, a, b, tol=1.0):
    """Index of a segment whose end points are within ``tol`` cells of a and b (either order)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d1 = np.maximum(np.hypot(*(lines.p0 - a).T), np.hypot(*(lines.p1 - b).T))
    d2 = np.maximum(np.hypot(*(lines.p0 - b).T), np.hypot(*(lines.p1 - a).T))
    d = np.minimum(d1, d2)
    return int(np.argmin(d)) if d.min() <= tol else None


def test_axis_aligned_room_walls_and_corners():
    occ = _draw(ROOM, (80, 80), (0.0, 10, 10))
    f = extract_features(occ)
    # five walls (the west wall is split by the door), each found once, end points within a cell
    assert len(f.lines) == 5
    for (ax, ay), (bx, by) in ROOM:
        assert _match(f.lines, (ax + 10, ay + 10), (bx + 10, by + 10)) is not None
    # four 90-degree corners at the room's corners, none at the door jambs
    assert len(f.corners) == 4
    np.testing.assert_allclose(np.degrees(f.corners.opening), 90.0, atol=0.5)
    want = np.array([[10, 10], [50, 10], [50, 60], [10, 60]], float)
    d = np.hypot(*(f.corners.xy[:, None, :] - want[None]).transpose(2, 0, 1))
    assert d.min(axis=0).max() < 0.5
    # arms point along the walls away from the corner: the south-west corner has arms 0 and 90 deg
    k = int(np.argmin(np.hypot(*(f.corners.xy - [10, 10]).T)))
    np.testing.assert_allclose(np.degrees(f.corners.phi[k]), [0.0, 90.0], atol=0.5)


def test_rotated_room_lines_within_a_degree():
    th = math.radians(30.0)
    occ = _draw(ROOM, (120, 120), (th, 60, 15))
    f = extract_features(occ)
    assert len(f.lines) == 5
    # directions of the long walls: 30 and 120 degrees
    long = f.lines.length > 25
    ang = np.degrees(f.lines.angle[long])
    assert np.all(np.minimum(np.abs(ang - 30), np.abs(ang - 120)) < 1.0)
    assert len(f.corners) == 4
    np.testing.assert_allclose(np.degrees(f.corners.opening), 90.0, atol=1.5)


def test_t_junction_gives_two_corners():
    segs = [((0, 20), (60, 20)), ((30, 20), (30, 50))]
    f = extract_features(_draw(segs, (70, 70)))
    assert len(f.lines) == 2
    assert len(f.corners) == 2          # left-up and up-right; the straight 180-degree pair is no corner
    np.testing.assert_allclose(f.corners.xy, [[30, 20], [30, 20]], atol=0.5)


def test_tristate_input_and_empty():
    tri = np.full((30, 30), -1, np.int8)
    assert len(extract_lines(tri)) == 0
    assert len(extract_corners(extract_lines(tri))) == 0
    tri[10, 2:25] = 1
    tri[11, :] = 0
    assert len(extract_lines(tri)) == 1


def test_bad_input():
    with pytest.raises(ValueError, match="2-D"):
        extract_lines(np.zeros(5, bool))
    with pytest.raises(ValueError, match="dtype"):
        extract_lines(np.zeros((5, 5), float))
    with pytest.raises(ValueError, match="min_length"):
        FeatureParams(min_length=0)


def test_cells_to_world():
    spec = GridSpec(0.1, -1.0, 2.0, 10, 10)
    np.testing.assert_allclose(cells_to_world([[0, 0], [3, 1]], spec), [[-0.95, 2.05], [-0.65, 2.15]])


def test_box_pairs_are_the_overlapping_pairs_in_triu_order():
    """The corner search's candidate pairs: exactly the pairs whose grown boxes overlap, ordered as
    ``np.triu_indices`` (so the corners come out as from all pairs)."""
    rng = np.random.default_rng(3)
    p0 = rng.uniform(0, 200, (150, 2))
    p1 = p0 + rng.normal(0, 15, (150, 2))
    d = p1 - p0
    lines = Lines(p0, p1, np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi), np.hypot(d[:, 0], d[:, 1]),
                  np.ones(150, np.int64))
    i, j = box_pairs(lines, 3.5)
    ti, tj = np.triu_indices(150, 1)
    lo, hi = np.minimum(p0, p1) - 3.5, np.maximum(p0, p1) + 3.5
    keep = (lo[ti] <= hi[tj]).all(1) & (lo[tj] <= hi[ti]).all(1)
    assert np.array_equal(i, ti[keep]) and np.array_equal(j, tj[keep])
    assert 0 < len(i) < len(ti)
