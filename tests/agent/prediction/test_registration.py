"""Registration recovers a known rigid transform; Ψ equals the formula; brute force is exact."""
import dataclasses
import math

import cv2
import numpy as np
import pytest

from pslam.agent.prediction.features import extract_features
from pslam.agent.prediction.registration import (
    RegistrationConfig,
    RigidTransform,
    brute_force_search,
    candidate_transforms,
    register,
    window_centre,
)
from pslam.agent.prediction.similarity import (
    crop_window,
    dice,
    dice_counts,
    psi_from_counts,
    sample_transformed,
    score_transforms,
)
from pslam.core.geometry import GridSpec

# a room with a door and an inner partition (cell coordinates)
ROOM = [((0, 0), (40, 0)), ((40, 0), (40, 50)), ((40, 50), (0, 50)), ((0, 50), (0, 30)), ((0, 20), (0, 0)),
        ((10, 50), (10, 38)), ((25, 20), (40, 20))]


def _draw(img, pose):
    th, x0, y0 = pose
    c, s = math.cos(th), math.sin(th)
    for (ax, ay), (bx, by) in ROOM:
        pa = (x0 + c * ax - s * ay, y0 + s * ax + c * ay)
        pb = (x0 + c * bx - s * by, y0 + s * bx + c * by)
        cv2.line(img, tuple(int(round(v * 16)) for v in pa), tuple(int(round(v * 16)) for v in pb), 1, 1,
                 cv2.LINE_8, shift=4)


def _two_copies(theta2_deg):
    """Copy A at (20, 20) unrotated, copy B rotated by theta2 at (190, 100) with its back half unknown."""
    H, W = 200, 240
    occ = np.zeros((H, W), np.uint8)
    P1 = (0.0, 20.0, 20.0)
    P2 = (math.radians(theta2_deg), 190.0, 100.0)
    _draw(occ, P1)
    _draw(occ, P2)
    grid = np.where(occ > 0, 1, 0).astype(np.int8)
    yy, xx = np.mgrid[0:H, 0:W]
    c2, s2 = math.cos(P2[0]), math.sin(P2[0])
    lx = c2 * (xx - P2[1]) + s2 * (yy - P2[2])          # B's own frame
    ly = -s2 * (xx - P2[1]) + c2 * (yy - P2[2])
    grid[(ly > 25) & (ly < 70) & (lx > -20) & (lx < 60)] = -1     # B's back half is unexplored
    # expected Γ (B -> A): q = R(th1 - th2)(p - p2) + p1
    th = P1[0] - P2[0]
    c, s = math.cos(th), math.sin(th)
    t = np.array(P1[1:]) - np.array([[c, -s], [s, c]]) @ np.array(P2[1:])
    return grid, RigidTransform(th, t[0], t[1])


@pytest.mark.parametrize("theta2_deg", [90.0, 107.0, 200.0])
def test_registration_recovers_rotation_and_translation(theta2_deg):
    grid, want = _two_copies(theta2_deg)
    f = extract_features(grid)
    c2, s2 = math.cos(math.radians(theta2_deg)), math.sin(math.radians(theta2_deg))
    cx, cy = 190 + c2 * 20 - s2 * 12, 100 + s2 * 20 + c2 * 12     # a point in B's seen front half
    win = (int(cy) - 35, int(cx) - 35, 70, 70)
    r0, c0, h, w = win
    xy = f.corners.xy
    inwin = (xy[:, 0] >= c0) & (xy[:, 0] < c0 + w) & (xy[:, 1] >= r0) & (xy[:, 1] < r0 + h)
    res = register(grid, win, f.corners.subset(inwin), f.corners, config=RegistrationConfig(min_shift=20))
    assert res.transform is not None
    dth = math.degrees(math.remainder(res.transform.theta - want.theta, 2 * math.pi))
    assert abs(dth) <= 1.0
    # every cell of the window lands within a cell of where the true transform puts it
    corners = np.array([[c0, r0], [c0 + w, r0], [c0, r0 + h], [c0 + w, r0 + h]], float)
    err = np.hypot(*(res.transform.apply(corners) - want.apply(corners)).T)
    assert err.max() <= 1.0
    assert res.psi > 0.7


def test_psi_formula_on_hand_made_arrays():
    S = np.array([[1, 1, 0],
                  [0, 1, -1],
                  [1, -1, 0]], np.int8)
    C = np.array([[1, 0, 0],
                  [1, 1, 1],
                  [-1, 1, 0]], np.int8)
    # known in both: (0,0) (0,1) (0,2) (1,0) (1,1) (2,2)
    # I: (0,0) (1,1) -> 2 ; J(S) on M: (0,0) (0,1) (1,1) -> 3 ; J(C) on M: (0,0) (1,0) (1,1) -> 3
    assert dice_counts(S, C) == (2, 3, 3, 6)
    assert dice(S, C) == pytest.approx(2 * 2 / (3 + 3))
    assert dice(S, S) == 1.0
    assert dice(np.zeros((2, 2), np.int8), np.zeros((2, 2), np.int8)) == 0.0
    known = np.zeros((3, 3), bool)
    known[0] = True
    assert dice(S, C, known) == pytest.approx(2 * 1 / (2 + 1))


def test_score_transforms_matches_formula_and_sampling():
    rng = np.random.default_rng(3)
    grid = rng.choice(np.array([-1, 0, 1], np.int8), size=(60, 70), p=[0.3, 0.5, 0.2])
    win = (10, 12, 20, 25)
    theta = np.array([0.0, 0.4, math.pi / 2, 2.5])
    tx = np.array([20.0, 5.3, 60.0, 40.0])
    ty = np.array([15.0, -2.0, 3.0, 50.0])
    counts = score_transforms(grid, win, theta, tx, ty)
    S = crop_window(grid, win)
    for k in range(len(theta)):
        C = sample_transformed(grid, win, theta[k], tx[k], ty[k])
        assert tuple(counts[k, :4]) == dice_counts(S, C)
        assert counts[k, 4] == int(((S < 0) & (C >= 0)).sum())
        assert psi_from_counts(counts[k:k + 1])[0] == pytest.approx(dice(S, C))


def test_brute_force_equals_direct_evaluation():
    grid, want = _two_copies(90.0)
    win = (77, 153, 70, 70)
    config = RegistrationConfig(min_shift=20)
    bf = brute_force_search(grid, win, rotations_deg=[0.0, 90.0, 180.0, 270.0], config=config)
    assert bf.transform is not None
    # its Ψ is what the registration's own scorer gives for the same transform
    c = score_transforms(grid, win, [bf.transform.theta], [bf.transform.tx], [bf.transform.ty])
    assert psi_from_counts(c)[0] == pytest.approx(bf.psi, abs=1e-6)
    assert abs(math.degrees(math.remainder(bf.transform.theta - want.theta, 2 * math.pi))) < 1e-6
    # registration reaches the brute-force optimum on this exact 90-degree copy
    f = extract_features(grid)
    xy = f.corners.xy
    inwin = (xy[:, 0] >= 153) & (xy[:, 0] < 223) & (xy[:, 1] >= 77) & (xy[:, 1] < 147)
    reg = register(grid, win, f.corners.subset(inwin), f.corners, config=config)
    assert reg.psi >= bf.psi - 1e-9


def test_candidate_transform_maps_control_points():
    from pslam.agent.prediction.features import Corners
    t = Corners(np.array([[10.0, 5.0]]), np.array([[0.0, math.pi / 2]]), np.array([math.pi / 2]))
    r = Corners(np.array([[50.0, 40.0]]), np.array([[math.pi / 2, math.pi]]), np.array([math.pi / 2]))
    th, tx, ty, _, _ = candidate_transforms(t, r)
    assert len(th) == 1 and th[0] == pytest.approx(math.pi / 2)
    tf = RigidTransform(th[0], tx[0], ty[0])
    np.testing.assert_allclose(tf.apply(t.xy), r.xy, atol=1e-9)
    np.testing.assert_allclose(tf.inverse().apply(tf.apply([[3.0, 4.0]])), [[3.0, 4.0]], atol=1e-9)


def test_to_world_consistent_with_cell_transform():
    spec = GridSpec(0.1, -1.55, 2.35, 100, 80)
    tf = RigidTransform(0.7, 12.0, -3.0)
    th, Tx, Ty = tf.to_world(spec)
    p = np.array([[10.0, 20.0], [33.0, 7.0]])
    P = np.stack([spec.origin_x + (p[:, 0] + 0.5) * 0.1, spec.origin_y + (p[:, 1] + 0.5) * 0.1], -1)
    q = tf.apply(p)
    Q = np.stack([spec.origin_x + (q[:, 0] + 0.5) * 0.1, spec.origin_y + (q[:, 1] + 0.5) * 0.1], -1)
    c, s = math.cos(th), math.sin(th)
    np.testing.assert_allclose(np.stack([c * P[:, 0] - s * P[:, 1] + Tx, s * P[:, 0] + c * P[:, 1] + Ty], -1), Q)


def test_window_centre_and_errors():
    np.testing.assert_allclose(window_centre((10, 20, 5, 7)), [23.0, 12.0])
    with pytest.raises(ValueError, match="positive size"):
        score_transforms(np.zeros((5, 5), np.int8), (0, 0, 0, 3), [0.0], [0.0], [0.0])
    with pytest.raises(ValueError, match="same shape"):
        dice(np.zeros((2, 2), np.int8), np.zeros((3, 3), np.int8))
    with pytest.raises(ValueError, match="integer tri-state"):
        dice(np.zeros((2, 2), float), np.zeros((2, 2), float))


def _window_and_corners(grid, theta2_deg, arm_error_deg=0.0):
    """The test window on copy B's seen half, its corners (arms turned by ``arm_error_deg``, as a
    corner estimate errs) and the map's."""
    f = extract_features(grid)
    c2, s2 = math.cos(math.radians(theta2_deg)), math.sin(math.radians(theta2_deg))
    cx, cy = 190 + c2 * 20 - s2 * 12, 100 + s2 * 20 + c2 * 12
    win = (int(cy) - 35, int(cx) - 35, 70, 70)
    r0, c0, h, w = win
    xy = f.corners.xy
    inwin = (xy[:, 0] >= c0) & (xy[:, 0] < c0 + w) & (xy[:, 1] >= r0) & (xy[:, 1] < r0 + h)
    target = f.corners.subset(inwin)
    target = dataclasses.replace(target, phi=target.phi + math.radians(arm_error_deg))
    return win, target, f.corners


@pytest.mark.parametrize("theta2_deg", [90.0, 180.0])
def test_a_right_angle_between_rooms_is_recovered_exactly(theta2_deg):
    """A corner pair's rotation carries its arms' angle error (0.6° here, off the refinement's
    0.5° steps); refined about the right angle it is within ``snap_deg`` of, it is exact."""
    grid, want = _two_copies(theta2_deg)
    win, target, ref = _window_and_corners(grid, theta2_deg, arm_error_deg=0.6)
    snapped = register(grid, win, target, ref, config=RegistrationConfig(min_shift=20))
    free = register(grid, win, target, ref, config=RegistrationConfig(min_shift=20, snap_deg=0.0))
    assert abs(math.remainder(snapped.transform.theta - want.theta, 2 * math.pi)) < 1e-9
    assert abs(math.remainder(free.transform.theta - want.theta, 2 * math.pi)) > math.radians(0.05)
    assert snapped.psi >= free.psi


def test_snap_deg_leaves_oblique_rotations_alone():
    grid, _ = _two_copies(107.0)
    win, target, ref = _window_and_corners(grid, 107.0, arm_error_deg=0.6)
    a = register(grid, win, target, ref, config=RegistrationConfig(min_shift=20))
    b = register(grid, win, target, ref, config=RegistrationConfig(min_shift=20, snap_deg=0.0))
    assert a.transform == b.transform and a.psi == b.psi
    with pytest.raises(ValueError, match="snap_deg"):
        RegistrationConfig(snap_deg=-1.0)
