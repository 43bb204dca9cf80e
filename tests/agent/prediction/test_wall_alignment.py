"""Predicted walls aligned to observed wall lines (:mod:`pslam.agent.prediction.wall_alignment`)."""
import numpy as np

from pslam.agent.prediction.features import extract_lines
from pslam.agent.prediction.wall_alignment import FineMap, align_walls, wall_thickness
from pslam.core.tristate import downsample_tristate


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


def _fine_map(face_row: int):
    """A fine 80 x 120 raster (0.05 m cells, factor 2 to the 40 x 60 prediction raster): floor
    below a wall seen from below whose face is fine row ``face_row`` (coarse row 10: fine rows 20
    / 21), cols 0-49; and, apart, a wall 1 fine cell thick seen from both sides (fine cols 100-101,
    rows 40-70, floor either side), from which the walls' thickness is measured."""
    fine = np.full((80, 120), -1, np.int8)
    fine[10:face_row, 0:50] = 0
    fine[face_row, 0:50] = 1
    fine[40:71, 94:100] = 0
    fine[40:71, 100:102] = 1
    fine[40:71, 102:108] = 0
    return fine


def test_wall_thickness_is_measured_on_walls_seen_from_both_sides():
    fine = _fine_map(20)
    assert wall_thickness(fine) == 1                 # faces in adjacent fine cells
    thick = fine.copy()
    thick[40:71, 100:104] = 1                        # four cells: faces three apart
    assert wall_thickness(thick) == 3
    thin = fine.copy()
    thin[40:71, 101] = 0                             # one-cell runs only: not a measure
    assert wall_thickness(thin) is None
    assert wall_thickness(fine[:, :90]) is None      # no wall seen from both sides


def test_the_hidden_side_stays_only_where_the_observed_wall_reaches_it():
    cols = np.arange(5, 20)
    rows = np.full(len(cols), 11)                    # the coarse row behind the wall on coarse row 10
    for face_row, reached in ((20, False), (21, True)):
        fine = _fine_map(face_row)
        tri, _ = downsample_tristate(fine, 2)
        assert (tri[10, 0:25] == 1).all() and (tri[11, 0:25] == -1).all()
        lines = extract_lines(tri == 1)
        r, c, v = align_walls(rows, cols, np.ones(len(cols), np.int8), lines, 10, tri, tri < 0,
                              fine=FineMap(fine, 2, (0, 0)))
        # face in the near half (fine row 20), far face one cell on (21): still coarse row 10, so
        # nothing of the wall is on row 11; face on 21, far face on 22: row 11 holds the wall
        assert (_cells(r, c, v, 1) == [(11, k) for k in range(5, 20)]) is reached, face_row
        r, c, v = align_walls(rows, cols, np.ones(len(cols), np.int8), lines, 10, tri, tri < 0)
        assert len(r) == len(cols)                   # without the fine map the hidden side stays
        shifted = np.pad(fine, ((1, 0), (1, 0)), constant_values=-1)     # the coarse grid at phase 1
        assert (downsample_tristate(shifted, 2, offset=(1, 1))[0] == tri).all()
        r, c, v = align_walls(rows, cols, np.ones(len(cols), np.int8), lines, 10, tri, tri < 0,
                              fine=FineMap(shifted, 2, (1, 1)))
        assert (len(r) == len(cols)) is reached, face_row
