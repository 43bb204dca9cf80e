"""Occupancy grid: ray integration geometry, copy-on-write sharing, growth, views."""
import numpy as np
import pytest

from pslam.agent.slam.occupancy_grid import GridConfig, MapStore, OccupancyGrid


def _grid(**kw) -> OccupancyGrid:
    return MapStore(GridConfig(**kw)).new_grid()


def _state_at(g: OccupancyGrid, xy):
    tri = g.tri_state()
    rc = g.spec.world_to_cell(np.asarray(xy, float))
    return tri[rc[:, 0], rc[:, 1]]


def test_synthetic_scan_free_occupied_unknown():
    """A fan of beams hitting a wall at x = 2 m: free before it, occupied on it, unknown behind."""
    g = _grid()
    angles = np.linspace(-0.3, 0.3, 61)
    ranges = 2.0 / np.cos(angles)                      # wall x = 2.0 seen from the origin
    for _ in range(3):
        g.integrate_scan((0.0, 0.0, 0.0), ranges, angles, max_range=30.0)
    ys = np.linspace(-0.25, 0.25, 9)                   # inside the fan at x = 1 m (|y| < 0.31)
    free = _state_at(g, np.stack([np.full(9, 1.0), ys], 1))
    wall = _state_at(g, np.stack([np.full(9, 2.02), ys], 1))
    behind = _state_at(g, np.stack([np.full(9, 2.5), ys], 1))
    assert np.all(free == 0)
    assert np.all(wall == 1)
    assert np.all(behind == -1)
    # outside the fan nothing was observed
    assert np.all(_state_at(g, [[0.5, 1.5], [-1.0, 0.0]]) == -1)
    # probability / log-odds views agree with the tri-state view
    p = g.probability()
    rc = g.spec.world_to_cell(np.array([[1.0, 0.0], [2.02, 0.0], [2.5, 0.0]]))
    assert p[rc[0, 0], rc[0, 1]] < 0.3 and p[rc[1, 0], rc[1, 1]] > 0.7
    assert p[rc[2, 0], rc[2, 1]] == pytest.approx(0.5)
    lo = g.log_odds_at([[1.0, 0.0], [2.02, 0.0]])
    assert lo[0] < 0 < lo[1]
    assert g.log_odds().max() <= g.config.l_max + 1e-6


def test_max_range_and_invalid_beams():
    """A no-return beam clears free space only (up to usable_range or the max range); 0 / NaN /
    short beams do nothing."""
    g = _grid(usable_range=5.0)
    angles = np.array([0.0, np.pi / 2, np.pi, -np.pi / 2])
    ranges = np.array([30.0, 0.0, np.nan, 0.02])       # no return, dropout, NaN, below min_range
    g.integrate_scan((0.0, 0.0, 0.0), ranges, angles, max_range=30.0)
    assert np.all(_state_at(g, [[1.0, 0.0], [4.5, 0.0]]) == 0)
    assert not np.any(g.tri_state() == 1)
    assert np.all(_state_at(g, [[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [5.6, 0.0]]) == -1)


def test_no_return_of_a_short_range_lidar_clears_only_up_to_its_range():
    """A 4 m lidar's "no return" says nothing about space beyond 4 m, even below usable_range."""
    g = _grid(usable_range=15.0, bounds=(-16.0, -16.0, 16.0, 16.0))
    g.integrate_scan((0.0, 0.0, 0.0), np.array([4.0]), np.array([0.0]), max_range=4.0)
    assert np.all(_state_at(g, [[1.0, 0.0], [3.8, 0.0]]) == 0)
    assert np.all(_state_at(g, [[4.3, 0.0], [8.0, 0.0], [14.0, 0.0]]) == -1)


def test_likelihood_field_subcell_wall():
    """Hit means put the field's ridge on the wall even when it is not on a cell centre."""
    g = _grid()
    angles = np.linspace(-0.4, 0.4, 81)
    for wall_x in (2.013,):
        ranges = wall_x / np.cos(angles)
        for _ in range(4):
            g.integrate_scan((0.0, 0.0, 0.0), ranges, angles, max_range=30.0)
        f = g.likelihood_field()
        row = g.spec.world_to_cell(np.array([[0.0, 0.0]]))[0, 0]
        xs = g.spec.cell_to_world(np.stack([np.full(g.spec.width, row), np.arange(g.spec.width)], 1))[:, 0]
        prof = f[row]
        k = int(np.argmax(prof))
        # parabolic peak through the three samples around the maximum
        a, b, c = prof[k - 1], prof[k], prof[k + 1]
        peak = xs[k] + 0.5 * (a - c) / (a - 2 * b + c) * g.spec.resolution
        assert abs(peak - wall_x) < 0.01


def test_copy_on_write_sharing_and_release():
    store = MapStore(GridConfig())
    g = store.new_grid()
    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    g.integrate_scan((0.0, 0.0, 0.0), np.full(181, 4.0), angles, 30.0)
    used = store.tiles_in_use
    before = g.log_odds().copy()
    copies = [g.copy() for _ in range(100)]
    assert store.tiles_in_use == used                  # 100 copies share every tile
    assert copies[0].unique_tiles() == 0
    h = copies[0]
    h.integrate_scan((0.3, 0.0, 0.0), np.full(181, 3.0), angles, 30.0)
    assert np.array_equal(g.log_odds(), before)        # the original is untouched
    assert not np.array_equal(h.log_odds(), before)
    assert 0 < h.unique_tiles() < used
    assert store.tiles_in_use < 2 * used
    for c in copies:
        c.release()
    assert store.tiles_in_use == used
    g.release()
    assert store.tiles_in_use == 0


def test_grows_by_whole_tiles_and_keeps_cells():
    g = _grid(usable_range=5.0)
    angles = np.linspace(-np.pi / 2, np.pi / 2, 91)
    g.integrate_scan((0.0, 0.0, 0.0), np.full(91, 2.0), angles, 30.0)
    spec0 = g.spec
    lo0 = g.log_odds()
    g.integrate_scan((-20.0, -15.0, np.pi), np.full(91, 2.0), angles, 30.0)
    spec1 = g.spec
    assert spec1.origin_x < spec0.origin_x and spec1.origin_y < spec0.origin_y
    assert spec1.width > spec0.width and spec1.height > spec0.height
    c0 = int(round((spec0.origin_x - spec1.origin_x) / spec1.resolution))
    r0 = int(round((spec0.origin_y - spec1.origin_y) / spec1.resolution))
    lo1 = g.log_odds()
    assert np.array_equal(lo1[r0:r0 + spec0.height, c0:c0 + spec0.width], lo0)


def test_fixed_bounds_clip():
    g = _grid(bounds=(-1.0, -1.0, 1.0, 1.0))
    spec = g.spec
    g.integrate_scan((0.0, 0.0, 0.0), np.array([5.0]), np.array([0.0]), 30.0)
    assert g.spec == spec
    assert np.all(_state_at(g, [[0.5, 0.0]]) == 0)


def test_config_validation():
    with pytest.raises(ValueError):
        GridConfig(resolution=0)
    with pytest.raises(ValueError):
        GridConfig(tile_size=12)
    with pytest.raises(ValueError):
        GridConfig(l_min=-10)


def test_change_log_holds_exactly_the_cells_whose_tri_state_a_scan_changed():
    """Scan after scan, the logged cells are the ones whose tri-state differs from before the scan
    (the same fixed-bounds grid, so indices are stable); a too-small log says it overflowed."""
    from pslam.agent.map_views import tristate_lut
    from pslam.agent.slam.occupancy_grid import LOGODDS_SCALE, ChangeLog

    g = _grid(bounds=(-4.0, -4.0, 4.0, 4.0))
    c = g.config
    log = ChangeLog(tristate_lut(int(round(c.occupied_logodds * LOGODDS_SCALE)),
                                 int(round(c.free_logodds * LOGODDS_SCALE))))
    angles = np.linspace(-1.2, 1.2, 121)
    ranges = 2.0 / np.cos(angles)
    changed_total = 0
    for k in range(4):               # the first scans change cells; once saturated, none
        before = g.tri_state()
        g.integrate_scan((0.1 * k, 0.0, 0.05 * k), ranges, angles, 30.0, changes=log)
        after = g.tri_state()
        expected = np.flatnonzero((before != after).ravel())
        assert not log.overflowed
        np.testing.assert_array_equal(np.unique(log.indices()), expected)
        changed_total += len(expected)
    assert changed_total > 100
    small = ChangeLog(log.lut, capacity=3)
    g.integrate_scan((-1.0, 0.5, 2.0), ranges, angles, 30.0, changes=small)
    assert small.overflowed and len(small.indices()) == 3
    with pytest.raises(ValueError, match="lut"):
        ChangeLog(np.zeros(10, np.int8))
