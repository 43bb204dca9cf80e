"""Tests of the lidar ray caster and scan model (pslam/sim/lidar.py)."""
import dataclasses
import math

import numpy as np
import pytest
from pymunk_raycast import pymunk_reference_scan, pymunk_space_from_segments

from pslam.core.geometry import Pose2D
from pslam.sim.lidar import (
    U_EPS,
    Lidar,
    LidarConfig,
    LidarScan,
    RayCaster,
)
from pslam.sim.world.world import world_from_dict

ROOM_W, ROOM_H = 10.0, 6.0
WALL_COLORS = {"south": (255, 0, 0), "east": (0, 255, 0), "north": (0, 0, 255), "west": (200, 200, 0)}


@pytest.fixture(scope="module")
def room():
    """A 10 m × 6 m rectangular room, one coloured wall per side."""
    W, H = ROOM_W, ROOM_H
    d = {
        "name": "room",
        "bounds": [-1, -1, W + 1, H + 1],
        "poses": {"start": [3, 2, 0]},
        "walls": [
            {"points": [[0, 0], [W, 0]], "color": list(WALL_COLORS["south"])},
            {"points": [[W, 0], [W, H]], "color": list(WALL_COLORS["east"])},
            {"points": [[W, H], [0, H]], "color": list(WALL_COLORS["north"])},
            {"points": [[0, H], [0, 0]], "color": list(WALL_COLORS["west"])},
        ],
    }
    return world_from_dict(d)


def room_truth(x, y, ang):
    """Analytic distance to the room's walls along world angles ``ang`` and the side hit."""
    c, s = np.cos(ang), np.sin(ang)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (ROOM_W - x) / c, np.where(c < 0, -x / c, np.inf))
        ty = np.where(s > 0, (ROOM_H - y) / s, np.where(s < 0, -y / s, np.inf))
    side_x = np.where(c > 0, "east", "west")
    side_y = np.where(s > 0, "north", "south")
    return np.minimum(tx, ty), np.where(tx < ty, side_x, side_y), np.abs(tx - ty)


def brute_force(segs, ox, oy, ang, max_range=np.inf):
    """All rays × all segments in numpy, the same hit rule as the caster."""
    ox = np.broadcast_to(np.asarray(ox, float), ang.shape)[:, None]
    oy = np.broadcast_to(np.asarray(oy, float), ang.shape)[:, None]
    dx, dy = np.cos(ang)[:, None], np.sin(ang)[:, None]
    px, py = segs[None, :, 0], segs[None, :, 1]
    ex, ey = segs[None, :, 2] - px, segs[None, :, 3] - py
    wx, wy = px - ox, py - oy
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * ey - wy * ex) / denom
        u = (wx * dy - wy * dx) / denom
    ok = (denom != 0) & (t >= 0) & (u >= -U_EPS) & (u <= 1 + U_EPS)
    t = np.where(ok, t, np.inf)
    # exactly collinear: the nearer endpoint (0 when the origin lies on the segment)
    col = (denom == 0) & (wx * dy - wy * dx == 0)
    t0, t1 = wx * dx + wy * dy, (wx + ex) * dx + (wy + ey) * dy
    tc = np.where(np.maximum(t0, t1) < 0, np.inf, np.maximum(np.minimum(t0, t1), 0.0))
    t = np.where(col, tc, t)
    i = np.argmin(t, axis=1)  # first index among ties
    d = t[np.arange(len(ang)), i]
    i = np.where(np.isfinite(d) & (d <= max_range), i, -1).astype(np.int32)
    d = np.where(i >= 0, d, np.inf)
    return d, i, t


def check_against_brute(rc, segs, ox, oy, ang, max_range=np.inf):
    d, i = rc.cast([ox, oy], ang, max_range)
    bd, bi, t = brute_force(segs, ox, oy, ang, max_range)
    assert d.dtype == np.float64 and i.dtype == np.int32 and d.shape == ang.shape
    np.testing.assert_array_equal(np.isfinite(d), np.isfinite(bd))
    np.testing.assert_allclose(d[np.isfinite(d)], bd[np.isfinite(bd)], rtol=0, atol=1e-9)
    # same segment, unless another one is hit at (numerically) the same distance
    diff = np.flatnonzero(i != bi)
    for k in diff:
        assert i[k] >= 0 and abs(t[k, i[k]] - bd[k]) < 1e-9
    return d, i


# ------------------------------------------------------------------------------ config
def test_default_angles_carmen_like():
    config = LidarConfig()
    a = config.angles()
    assert a.dtype == np.float64 and a.shape == (181,)
    np.testing.assert_allclose(np.degrees(a), np.arange(-90, 91), atol=1e-12)


def test_360_angles():
    a = LidarConfig(num_beams=360, fov_deg=360.0).angles()
    assert a.shape == (360,)
    np.testing.assert_allclose(np.degrees(a), np.arange(-180, 180), atol=1e-12)
    assert LidarConfig(num_beams=1, fov_deg=90).angles().tolist() == [0.0]
    np.testing.assert_allclose(np.degrees(LidarConfig(num_beams=3, fov_deg=90).angles()), [-45, 0, 45])


@pytest.mark.parametrize("kw, field", [
    ({"num_beams": 0}, "num_beams"), ({"num_beams": 2.5}, "num_beams"),
    ({"fov_deg": 0}, "fov_deg"), ({"fov_deg": 361}, "fov_deg"),
    ({"range_min": -0.1}, "range_min"), ({"range_max": 0.05}, "range_max"),
    ({"range_noise_std": -1}, "range_noise_std"), ({"dropout_prob": 1.5}, "dropout_prob"),
    ({"dropout_prob": -0.1}, "dropout_prob"), ({"mount_x": float("nan")}, "mount_x"),
])
def test_config_validation(kw, field):
    with pytest.raises(ValueError, match=field):
        LidarConfig(**kw)


def test_config_is_frozen():
    config = LidarConfig(num_beams=360.0)
    assert config.num_beams == 360 and isinstance(config.num_beams, int)
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.range_max = 4.0
    assert dataclasses.replace(config, range_max=4.0).range_max == 4.0


# ------------------------------------------------------------------------------ room
@pytest.mark.parametrize("pose", [(3, 2, 0), (5, 3, 1.0), (0.5, 5.5, -2.5), (9.2, 0.4, math.pi / 2),
                                  (7.3, 4.1, 3.0)])
@pytest.mark.parametrize("cell_size", [None, 0.5, 1.0, 0.37])
def test_room_analytic_ranges_and_colors(room, pose, cell_size):
    rc = RayCaster.from_world(room, cell_size=cell_size)
    lidar = Lidar(LidarConfig(num_beams=361, fov_deg=360), rc)
    p = Pose2D(*pose)
    scan = lidar.scan(p)
    assert isinstance(scan, LidarScan)
    assert scan.ranges.dtype == np.float32 and scan.colors.dtype == np.uint8
    assert scan.true_ranges.dtype == np.float64 and scan.colors.shape == (361, 3)
    truth, side, gap = room_truth(p.x, p.y, p.theta + scan.angles)
    np.testing.assert_allclose(scan.true_ranges, truth, rtol=0, atol=1e-9)
    np.testing.assert_allclose(scan.ranges, truth.astype(np.float32), rtol=1e-6)
    clear = gap > 1e-6  # away from the corners the wall hit is unambiguous
    want = np.array([WALL_COLORS[s] for s in side], np.uint8)
    np.testing.assert_array_equal(scan.colors[clear], want[clear])


def test_mount_offset(room):
    rc = RayCaster.from_world(room)
    scan = Lidar(LidarConfig(num_beams=3, fov_deg=180, mount_x=0.5), rc).scan(Pose2D(3, 2, 0))
    np.testing.assert_allclose(scan.true_ranges, [2.0, 6.5, 4.0], atol=1e-12)  # right, ahead, left


def test_range_semantics_noiseless(room):
    rc = RayCaster.from_world(room)
    config = LidarConfig(num_beams=4, fov_deg=360, range_min=0.3, range_max=5.0)
    # beams: -180° (west wall 3 m), -90° (south 0.2 m < range_min), 0° (east 7 m > range_max), 90° (north 5.8 m)
    scan = Lidar(config, rc).scan(Pose2D(3, 0.2, 0))
    assert scan.ranges.tolist() == [3.0, 0.0, 5.0, 5.0]
    np.testing.assert_allclose(scan.true_ranges, [3.0, 0.2, np.inf, np.inf], atol=1e-12)
    assert scan.seg_index.tolist() == [3, 0, -1, -1]
    np.testing.assert_array_equal(scan.colors, [WALL_COLORS["west"], (0, 0, 0), (0, 0, 0), (0, 0, 0)])


def test_range_semantics_with_noise(room):
    rc = RayCaster.from_world(room)
    config = LidarConfig(num_beams=360, fov_deg=360, range_min=0.3, range_max=5.0, range_noise_std=0.05,
                         dropout_prob=0.2)
    lidar = Lidar(config, rc)
    rng = np.random.default_rng(1)
    for _ in range(20):
        s = lidar.scan(Pose2D(2.5, 0.35, 0.4), rng)
        far = ~np.isfinite(s.true_ranges)
        dropped = s.ranges == 0.0
        assert np.all((s.ranges == np.float32(5.0)) | dropped | ~far)  # no hit -> max range (or dropout)
        assert np.all(s.ranges[~far] < np.float32(5.0))  # a hit never reads as max range
        hit = ~far & ~dropped
        assert np.all(s.ranges[hit] >= np.float32(0.3))
        assert np.all(np.abs(s.ranges[hit] - s.true_ranges[hit]) < 0.5)
        assert np.all(s.colors[dropped] == 0) and np.all(s.colors[far] == 0)
        assert np.all(s.colors[hit].max(axis=1) > 0)
        assert 0 < dropped.sum() < 360


def test_noise_statistics_and_dropout_rate(room):
    rc = RayCaster.from_world(room)
    config = LidarConfig()  # std 0.01 m, dropout 0.002
    lidar = Lidar(config, rc)
    rng = np.random.default_rng(12345)
    scans = [lidar.scan(Pose2D(5, 3, 0.7), rng) for _ in range(3000)]
    r = np.stack([s.ranges for s in scans]).astype(np.float64)
    t = np.stack([s.true_ranges for s in scans])
    assert np.all(np.isfinite(t))
    drop = r == 0.0
    n = drop.size
    rate = drop.mean()
    assert abs(rate - config.dropout_prob) < 5 * math.sqrt(config.dropout_prob / n)
    err = (r - t)[~drop]
    assert abs(err.mean()) < 5 * config.range_noise_std / math.sqrt(err.size)
    assert abs(err.std() / config.range_noise_std - 1) < 0.03
    # a larger dropout probability
    lidar2 = Lidar(LidarConfig(dropout_prob=0.25), rc)
    d2 = np.stack([lidar2.scan(Pose2D(5, 3, 0.7), rng).ranges for _ in range(200)]) == 0
    assert abs(d2.mean() - 0.25) < 5 * math.sqrt(0.25 * 0.75 / d2.size)


def test_determinism(room):
    rc = RayCaster.from_world(room)
    lidar = Lidar(LidarConfig(dropout_prob=0.1), rc)
    poses = [Pose2D(3, 2, 0.1), Pose2D(6, 4, -1.0)]
    a = [lidar.scan(p, np.random.default_rng(7)) for p in poses]
    b = [lidar.scan(p, np.random.default_rng(7)) for p in poses]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.ranges, y.ranges)
        np.testing.assert_array_equal(x.colors, y.colors)
    c = lidar.scan(poses[0], np.random.default_rng(8))
    assert not np.array_equal(a[0].ranges, c.ranges)
    # a fixed number of draws per scan: the generator state advances identically whatever is seen
    g1, g2 = np.random.default_rng(3), np.random.default_rng(3)
    lidar.scan(Pose2D(3, 2, 0), g1)
    lidar.scan(Pose2D(9.9, 0.05, 2), g2)
    assert g1.random() == g2.random()
    # noiseless scans equal the true ranges
    s = lidar.scan(poses[0], None)
    np.testing.assert_array_equal(s.ranges, s.true_ranges.astype(np.float32))


# ------------------------------------------------------------------------------ geometry vs brute force
def random_soup(rng, n, size, lmin, lmax):
    p = rng.uniform(0, size, (n, 2))
    a = rng.uniform(-np.pi, np.pi, n)
    L = rng.uniform(lmin, lmax, n)
    return np.hstack([p, p + L[:, None] * np.stack([np.cos(a), np.sin(a)], 1)])


@pytest.mark.parametrize("cell_size", [None, 0.3, 1.7])
def test_segment_soup_matches_brute_force(cell_size):
    rng = np.random.default_rng(0)
    segs = random_soup(rng, 60, 10.0, 0.2, 6.0)
    rc = RayCaster(segs, cell_size=cell_size)
    for _ in range(25):
        o = rng.uniform(-3, 13, 2)  # some origins outside the grid
        ang = rng.uniform(-np.pi, np.pi, 200)
        check_against_brute(rc, segs, o[0], o[1], ang)
        check_against_brute(rc, segs, o[0], o[1], ang, max_range=4.0)


def test_large_map_grid_matches_brute_force():
    rng = np.random.default_rng(5)
    segs = random_soup(rng, 5000, 60.0, 0.1, 2.5)
    rc = RayCaster(segs)
    assert rc.grid_shape[0] * rc.grid_shape[1] > 100 and rc.grid_entries >= len(segs)
    for _ in range(4):
        o = rng.uniform(0, 60, 2)
        ang = rng.uniform(-np.pi, np.pi, 250)
        check_against_brute(rc, segs, o[0], o[1], ang)
    # cast_many agrees with cast
    origins = rng.uniform(0, 60, (3, 2))
    angs = rng.uniform(-np.pi, np.pi, (3, 50))
    dm, im = rc.cast_many(origins, angs, 30.0)
    for m in range(3):
        d, i = rc.cast(origins[m], angs[m], 30.0)
        np.testing.assert_array_equal(dm[m], d)
        np.testing.assert_array_equal(im[m], i)


def test_axis_aligned_grid_walls_match_brute_force():
    """Walls lying exactly on cell borders, rays exactly along axes and through vertices."""
    segs = []
    for k in range(0, 9):
        segs.append([k, 0, k, 8])
        segs.append([0, k, 8, k])
    segs = np.array(segs, float)
    for h in (0.5, 1.0, 2.0):
        rc = RayCaster(segs, cell_size=h)
        for o in [(0.5, 0.5), (3.5, 2.5), (4.0, 4.5), (2.5, 3.0)]:
            ang = np.radians(np.arange(-180, 180, 5.0))
            check_against_brute(rc, segs, o[0], o[1], ang)


# ------------------------------------------------------------------------------ degenerate cases
def test_shared_endpoint_is_hit():
    # a straight wall split at (5, 0)... a ray along y = 0 meets exactly the shared vertex
    segs = np.array([[5, -1, 5, 0], [5, 0, 5, 1]], float)
    rc = RayCaster(segs)
    d, i = rc.cast([0.0, 0.0], np.array([0.0]))
    assert d[0] == 5.0 and i[0] == 0  # the lower index on a tie
    # a corner: the ray hits the apex of a wedge
    segs = np.array([[6, -1, 5, 0], [5, 0, 6, 1]], float)
    d, i = RayCaster(segs).cast([0.0, 0.0], np.array([0.0]))
    assert d[0] == 5.0 and i[0] == 0
    # a polyline vertex crossed at an oblique angle never lets the ray through
    rng = np.random.default_rng(2)
    pts = np.cumsum(rng.uniform(0.2, 1.0, (40, 2)) * [1, 0] + [[0, 0]], axis=0)
    pts[:, 1] = 5.0 + 0.3 * np.sin(pts[:, 0])
    poly = np.hstack([pts[:-1], pts[1:]])
    rc = RayCaster(poly)
    o = np.array([3.0, 0.0])
    ang = np.arctan2(pts[1:-1, 1] - o[1], pts[1:-1, 0] - o[0])  # aim at every interior vertex
    d, i = rc.cast(o, ang)
    assert np.all(i >= 0)
    np.testing.assert_allclose(d, np.hypot(*(pts[1:-1] - o).T), atol=1e-9)


def test_parallel_collinear_and_origin_on_segment():
    segs = np.array([[2, 1, 6, 1], [8, 0, 12, 0]], float)
    rc = RayCaster(segs)
    d, i = rc.cast([0.0, 0.0], np.array([0.0, math.pi]))
    # parallel to segment 0 (no hit); exactly collinear with segment 1: its near endpoint
    assert d[0] == 8.0 and i[0] == 1 and i[1] == -1
    d, i = rc.cast([10.0, 0.0], np.array([0.0, math.pi, math.pi / 2]))  # origin on segment 1
    assert d.tolist() == [0.0, 0.0, 0.0] and i.tolist() == [1, 1, 1]
    d, i = rc.cast([4.0, 1.0], np.array([-math.pi / 2, math.pi / 4]))  # origin on segment 0
    assert d.tolist() == [0.0, 0.0] and i.tolist() == [0, 0]
    d, i = rc.cast([3.0, 0.5], np.array([math.pi / 2]))
    assert d[0] == pytest.approx(0.5) and i[0] == 0


def test_empty_and_out_of_grid():
    d, i = RayCaster(np.zeros((0, 4))).cast([0, 0], np.linspace(0, 6, 7))
    assert np.all(np.isinf(d)) and np.all(i == -1)
    rc = RayCaster(np.array([[0, 0, 1, 0]], float))
    d, i = rc.cast([0.5, 5.0], np.array([math.pi / 2, -math.pi / 2, 0.0]))  # far outside, away / towards
    assert i.tolist() == [-1, 0, -1] and d[1] == pytest.approx(5.0)
    d, i = rc.cast([0.5, 5.0], np.array([-math.pi / 2]), max_range=4.9)
    assert i[0] == -1 and np.isinf(d[0])


def test_pymunk_reference_agrees(room):
    segs = room.segments()
    rc = RayCaster(segs)
    space = pymunk_space_from_segments(segs)
    ang = np.linspace(-3, 3, 50)
    d, i = rc.cast([3.3, 2.2], ang, 80.0)
    pd, pi_ = pymunk_reference_scan(space, [3.3, 2.2], ang, 80.0)
    np.testing.assert_allclose(d, pd, atol=1e-6)
    np.testing.assert_array_equal(i, pi_)
