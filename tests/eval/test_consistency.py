"""The revisit consistency score on a room whose scans are exact."""

import numpy as np
import pytest

from pslam.eval.consistency import ConsistencyConfig, revisit_consistency

W, H = 10.0, 6.0


def _box_ranges(pose, angles):
    """Exact ranges from ``pose`` inside the box [0, W] x [0, H]."""
    x, y, th = pose
    c, s = np.cos(angles + th), np.sin(angles + th)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (W - x) / c, np.where(c < 0, -x / c, np.inf))
        ty = np.where(s > 0, (H - y) / s, np.where(s < 0, -y / s, np.inf))
    return np.minimum(tx, ty)


def _two_laps():
    """Poses every 0.25 m around the rectangle 1.5 m inside the walls, twice; heading along the path."""
    corners = np.array([[1.5, 1.5], [8.5, 1.5], [8.5, 4.5], [1.5, 4.5], [1.5, 1.5]])
    pts = []
    for a, b in zip(corners[:-1], corners[1:]):
        n = int(round(np.hypot(*(b - a)) / 0.25))
        t = np.arange(n)[:, None] / n
        th = np.arctan2(*(b - a)[::-1])
        pts += [np.c_[a + t * (b - a), np.full(n, th)]]
    lap = np.concatenate(pts)
    poses = np.concatenate([lap, lap])
    travel = 0.25 * np.arange(len(poses))
    return poses, travel


def test_right_poses_score_the_noise_floor_and_a_turned_second_lap_scores_its_offset():
    poses, travel = _two_laps()
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    scans = [(_box_ranges(p, angles), angles) for p in poses]
    right = revisit_consistency(poses, scans, travel)
    assert right.points > 1000 and right.share > 0.9
    assert right.median_m < 1e-9 and right.mean_m < 3e-3         # exact scans; only the corners fit badly

    turned = poses.copy()                                        # second lap turned 1 deg about the room centre
    half = len(poses) // 2
    a = np.radians(1.0)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    centre = np.array([W / 2, H / 2])
    turned[half:, :2] = (turned[half:, :2] - centre) @ rot.T + centre
    turned[half:, 2] += a
    bad = revisit_consistency(turned, scans, travel)
    # walls 3-5.8 m from the centre move by 5-10 cm against the first lap (later parts of the
    # second lap also find the second lap's own start, which agrees with them)
    assert bad.median_m > 0.01 and bad.p90_m > 0.04 and bad.mean_m > 10 * right.mean_m


def test_the_score_refuses_mismatched_inputs():
    poses, travel = _two_laps()
    angles = np.linspace(-np.pi, np.pi, 36, endpoint=False)
    scans = [(_box_ranges(p, angles), angles) for p in poses]
    with pytest.raises(ValueError, match="one pose and one travel value per scan"):
        revisit_consistency(poses[:-1], scans, travel)
    with pytest.raises(ValueError, match="travel must not decrease"):
        revisit_consistency(poses, scans, travel[::-1])
    none = revisit_consistency(poses, scans, travel, ConsistencyConfig(gap_m=1e6))   # no revisits at all
    assert none.points == 0 and np.isnan(none.mean_m)


def test_on_a_real_log_the_reference_lines_up_and_dead_reckoning_does_not(carmen_dir):
    import warnings

    from pslam.eval.consistency import score_on_log
    from pslam.io.carmen import read_carmen
    from pslam.io.tum import read_tum
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = read_carmen(carmen_dir / "intel-noisy.log.gz", max_scans=300)
    ref = read_tum(carmen_dir / "intel-ref.tum")
    ts = log.scan_timestamps()
    odo = np.array([s.pose for s in log.scans])
    s = score_on_log(log, ref, {"odometry": (ts, odo)})
    assert s["reference"].points > 10000 and s["reference"].median_m < 0.02
    assert s["odometry"].median_m > 5 * s["reference"].median_m
    with pytest.raises(ValueError, match=r"short: poses for 297 of the 298 scans matched"):
        score_on_log(log, ref, {"short": (ts[:-1], odo[:-1])})


def test_the_chunks_hold_the_whole_score_and_show_where_it_fails():
    from pslam.eval.consistency import revisit_chunks
    poses, travel = _two_laps()
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    scans = [(_box_ranges(p, angles), angles) for p in poses]
    bent = poses.copy()
    k0 = int(np.searchsorted(travel, 28.0))               # 2 m of the second lap shifted 8 cm
    k1 = int(np.searchsorted(travel, 30.0))
    bent[k0:k1, 1] += 0.08
    config = ConsistencyConfig(chunk_m=2.0)
    whole = revisit_consistency(bent, scans, travel, config)
    parts = revisit_chunks(bent, scans, travel, config)
    assert sum(c.points for _, _, c in parts) == whole.points
    assert np.nansum([c.mean_m * c.points for _, _, c in parts]) == pytest.approx(whole.mean_m * whole.points)
    # the chunks that hold the shifted scans see the shift (on the walls it moves across); the rest do not
    hit = [c for i, j, c in parts if i < k1 and j > k0]
    assert hit and all(c.p90_m > 0.07 and c.mean_m > 0.01 for c in hit)
    assert max(c.mean_m for i, j, c in parts if j <= k0 or i >= k1) < 0.005


def _slab_ranges(pose, angles, y0=2.975, y1=3.025, x0=1.0, x1=9.0):
    """Exact ranges in the box with a wall 5 cm thick across it (faces y0 / y1, x in [x0, x1])."""
    r = _box_ranges(pose, angles)
    x, y, th = pose
    c, s = np.cos(angles + th), np.sin(angles + th)
    for face in (y0, y1):
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (face - y) / s
        hit = (t > 0) & (np.abs(x + t * c - (x0 + x1) / 2) <= (x1 - x0) / 2)
        r = np.where(hit, np.minimum(r, t), r)
    return r


def test_a_thin_wall_seen_from_its_two_sides_is_not_compared_with_same_side():
    """Two passes on either side of a wall 5 cm thick. All faces mixed, the true poses score the
    wall's thickness, and a second pass moved 5 cm onto the other face scores better than the
    truth; with ``same_side`` the truth scores zero, and a real error (the second pass 5 cm along
    the wall, which the end walls show) still scores its 5 cm."""
    angles = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    xs = np.arange(1.5, 8.5, 0.25)
    poses = np.concatenate([np.c_[xs, np.full(len(xs), 1.5), np.zeros(len(xs))],
                            np.c_[xs[::-1], np.full(len(xs), 4.5), np.full(len(xs), np.pi)]])
    travel = np.concatenate([0.25 * np.arange(len(xs)), 20.0 + 0.25 * np.arange(len(xs))])
    scans = [(_slab_ranges(p, angles), angles) for p in poses]

    def second_pass_moved(dx, dy):
        p = poses.copy()
        p[len(xs):, :2] += (dx, dy)
        return p

    mixed, same = ConsistencyConfig(), ConsistencyConfig(same_side=True)
    mixed_true = revisit_consistency(poses, scans, travel, mixed)
    mixed_onto_face = revisit_consistency(second_pass_moved(0.0, -0.05), scans, travel, mixed)
    assert mixed_true.median_m > 0.04 and mixed_onto_face.mean_m < 0.1 * mixed_true.mean_m   # the bias
    same_true = revisit_consistency(poses, scans, travel, same)
    assert same_true.p90_m < 1e-3 and same_true.points < mixed_true.points
    assert revisit_consistency(second_pass_moved(0.05, 0.0), scans, travel, same).median_m > 0.04
