"""Predicted walls aligned to observed wall lines (:mod:`pslam.agent.prediction.wall_alignment`)."""
import numpy as np

from pslam.agent.prediction.features import extract_lines
from pslam.agent.prediction.wall_alignment import align_walls


def _map():
    """A 40 x 60 raster, unknown but for an observed wall along row 10 (cols 0-24) with floor
    below it (rows 5-9, cols 0-24)."""
    tri = np.full((40, 60), -1, np.int8)
    tri[5:10, 0:25] = 0
    tri[10, 0:25] = 1
    return tri


def _cells(rows, cols, values, v):
    return sorted(zip(rows[values == v].tolist(), cols[values == v].tolist()))


def test_a_wall_one_cell_off_an_observed_line_moves_onto_it():
    tri = _map()
    lines = extract_lines(tri == 1)
    # the prediction continues the room: floor rows 5-9 and a wall on row 11 (one off), cols 30-39
    rr, cc = np.mgrid[5:12, 30:40]
    vals = np.where(rr == 11, 1, np.where(rr == 10, -1, 0))
    keep = vals >= 0
    rows, cols, values = rr[keep], cc[keep], vals[keep].astype(np.int8)
    r, c, v = align_walls(rows, cols, values, lines, 10, tri, tri < 0)
    assert _cells(r, c, v, 1) == [(10, k) for k in range(30, 40)]
    assert _cells(r, c, v, 0) == _cells(rows, cols, values, 0)      # the floor is untouched
    assert not ((r == 11) & (v == 1)).any()                          # the old row is no longer predicted


def test_the_hidden_side_of_an_observed_wall_stays():
    tri = _map()
    lines = extract_lines(tri == 1)
    cols = np.arange(5, 20)
    rows = np.full(len(cols), 11)                  # behind the observed wall: its cell on the line is seen
    r, c, v = align_walls(rows, cols, np.ones(len(cols), np.int8), lines, 10, tri, tri < 0)
    assert _cells(r, c, v, 1) == [(11, k) for k in range(5, 20)]


def test_a_wall_on_no_line_and_far_from_observed_walls_is_dropped():
    tri = _map()
    lines = extract_lines(tri == 1)
    far = (np.arange(25, 35), np.full(10, 45))     # a vertical wall far from row 10's line and its wall
    near = (np.arange(12, 20), np.full(8, 27))     # vertical, near the observed wall's end
    rows = np.concatenate([far[0], near[0]])
    cols = np.concatenate([far[1], near[1]])
    values = np.ones(len(rows), np.int8)
    r, c, v = align_walls(rows, cols, values, lines, 10, tri, tri < 0, drop_beyond=12)
    kept = set(zip(r.tolist(), c.tolist()))
    assert not kept & set(zip(*far))
    assert set(zip(near[0].tolist(), near[1].tolist())) <= kept
    r, c, v = align_walls(rows, cols, values, lines, 10, tri, tri < 0)      # drop_beyond 0: kept
    assert len(r) == len(rows)


def test_no_long_line_no_change():
    tri = _map()
    lines = extract_lines(tri == 1)
    rows, cols = np.full(5, 11), np.arange(30, 35)
    values = np.ones(5, np.int8)
    r, c, v = align_walls(rows, cols, values, lines, 1000, tri, tri < 0, drop_beyond=12)
    assert (r == rows).all() and (c == cols).all() and (v == values).all()
