"""The predictor's fast paths give exactly what the direct computations they replace give.

* the numba loop over the Hough pieces finds the segments of the numpy loop it replaced (kept
  here as the reference), end points equal to rounding;
* the scoring kernel gives the counts of the direct sampling, and its early stop only drops
  transforms that cannot pass the tests or be the registration's result;
* the layer kernels (verification at the hypotheses' cells, pruning by flood fill) and the frontier
  kernels give the masks of the whole-raster OpenCV versions they replaced (kept here as references).
"""
import math

import cv2
import numpy as np
import pytest

from pslam.agent.prediction import registration as registration_module
from pslam.agent.prediction.features import FeatureParams, extract_features, extract_lines
from pslam.agent.prediction.frontier import find_frontiers, predictable_unknown
from pslam.agent.prediction.hypothesis import HypothesisLayer, VerificationConfig
from pslam.agent.prediction.layer_ops import agreement_at, prune_mask
from pslam.agent.prediction.registration import RegistrationConfig, register
from pslam.agent.prediction.similarity import (
    crop_window,
    near_occupied,
    sample_transformed,
    score_for_search,
    score_transforms,
)
from synthetic import room_row, visible_cells, wall_raster

RES = 0.1

_raster, _visible, _room_row = wall_raster, visible_cells, room_row




def _exploration(n_maps=9, widths=(4.0, 4.0, 3.0, 4.0, 4.0)):
    """Maps of a growing exploration of a row of rooms (more viewpoints each time), then a wall
    moved by one cell, then an earlier map again (int8 tri-state, 0.1 m cells)."""
    walls, x_end = _room_row(list(widths))
    occ = _raster(walls, (110, 240))
    truth = np.where(occ, 1, 0).astype(np.int8)
    xs = np.cumsum([1.0] + list(widths))
    vps = [(x, 8.0) for x in np.arange(1.6, x_end - 1.0, 0.5)]
    for k in range(len(widths) - 1):
        vps += [(xs[k] + 0.85, 6.2), (xs[k] + widths[k] / 2, 4.5), (xs[k] + widths[k] - 0.8, 3.0)]
    maps = []
    for j in range(1, n_maps + 1):
        seen = _visible(occ, vps[:max(2, len(vps) * j // n_maps)])
        maps.append(np.where(seen, truth, -1).astype(np.int8))
    moved = maps[-1].copy()
    band = moved[60:75, :] == 1                     # a piece of wall one cell lower
    moved[60:75, :][band] = 0
    moved[59:74, :][band[:15]] = 1
    return maps + [moved, maps[len(maps) // 2], maps[-1]]


def _lines_equal(a, b):
    for f in ("p0", "p1", "angle", "length", "support"):
        assert np.array_equal(getattr(a.lines, f), getattr(b.lines, f)), f
    for f in ("xy", "phi", "opening", "lines"):
        assert np.array_equal(getattr(a.corners, f), getattr(b.corners, f)), f


def _reference_lines(occ, p: FeatureParams):
    """The wall segments as the numpy loop over the Hough pieces computed them (the reference of
    :func:`~pslam.agent.prediction.feature_kernels.wall_segments`): ``(p0, p1, support)`` before
    the end points are put in angle order."""
    img = occ.astype(np.uint8) * 255
    raw = cv2.HoughLinesP(img, 1.0, math.radians(p.hough_theta_deg), int(p.hough_threshold),
                          minLineLength=float(p.min_length), maxLineGap=float(p.max_gap))
    seg = raw.reshape(-1, 4).astype(np.float64)
    a0, a1 = seg[:, :2], seg[:, 2:]
    d = a1 - a0
    ln = np.hypot(d[:, 0], d[:, 1])
    a0, a1, d, ln = a0[ln > 0], a1[ln > 0], d[ln > 0], ln[ln > 0]
    ang = np.mod(np.arctan2(d[:, 1], d[:, 0]), np.pi)
    order = np.argsort(-ln, kind="stable")
    a0, a1, ang = a0[order], a1[order], ang[order]
    mid = 0.5 * (a0 + a1)
    ys, xs = np.nonzero(occ)
    pts = np.stack([xs, ys], -1).astype(np.float64)

    def pca(q):
        m = q.mean(0)
        e = q - m
        a = 0.5 * math.atan2(2.0 * (e[:, 0] * e[:, 1]).sum(), (e[:, 0] ** 2).sum() - (e[:, 1] ** 2).sum())
        return m, np.array([math.cos(a), math.sin(a)])

    def robust(q, m, dd):
        sel = np.abs((q - m) @ np.array([-dd[1], dd[0]])) <= 0.8
        if sel.sum() < 3:
            return m, dd
        m, dd = pca(q[sel])
        for _ in range(2):
            new = np.abs((q - m) @ np.array([-dd[1], dd[0]])) <= 0.8
            if new.sum() < 3 or np.array_equal(new, sel):
                break
            sel = new
            m, dd = pca(q[sel])
        return m, dd

    assigned = np.zeros(len(ang), bool)
    covered = np.zeros(len(pts), bool)
    out = []
    for i in range(len(ang)):
        if assigned[i]:
            continue
        ni = np.array([-math.sin(ang[i]), math.cos(ang[i])])
        rho = ni @ mid[i]
        dang = np.abs(((ang - ang[i]) + np.pi / 2) % np.pi - np.pi / 2)
        assigned |= (dang <= math.radians(p.merge_angle_deg)) & (np.abs(a0 @ ni - rho) <= p.merge_offset + 1) \
            & (np.abs(a1 @ ni - rho) <= p.merge_offset + 1)
        q = pts[np.abs(pts @ ni - rho) <= p.merge_offset]
        if len(q) < p.min_length:
            continue
        m, dd = pca(q)
        idx = np.flatnonzero(np.abs((pts - m) @ np.array([-dd[1], dd[0]])) <= p.merge_offset)
        s = (pts[idx] - m) @ dd
        o = np.argsort(s, kind="stable")
        idx, s = idx[o], s[o]
        brk = np.flatnonzero(np.diff(s) > p.max_gap)
        for a, b in zip(np.r_[0, brk + 1], np.r_[brk, len(s) - 1]):
            run = idx[a:b + 1]
            if s[b] - s[a] + 1.0 < p.min_length or np.count_nonzero(covered[run]) * 5 > 4 * len(run):
                continue
            mm, dr = robust(pts[run], m, dd)
            ss = (pts[run] - mm) @ dr
            out.append((mm + ss.min() * dr, mm + ss.max() * dr, len(run)))
            covered[run] = True
    return np.array([o[0] for o in out]), np.array([o[1] for o in out]), np.array([o[2] for o in out])


def test_wall_segment_kernel_equals_the_numpy_loop():
    """The numba merge-and-refit loop finds the numpy loop's segments on a growing exploration and
    on walls with cells flipped next to them, end points equal to rounding."""
    rng = np.random.default_rng(5)
    maps = [tri == 1 for tri in _exploration()]
    base = maps[-1]
    rr, cc = np.nonzero(cv2.dilate(base.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0)
    for _ in range(10):
        occ = base.copy()
        k = rng.choice(len(rr), 25, replace=False)
        occ[rr[k], cc[k]] = ~occ[rr[k], cc[k]]      # a few cells flipped next to the walls
        maps.append(occ)
    n_segments = 0
    for params in (FeatureParams(), FeatureParams(merge_offset=1.0, max_gap=1.5)):
        for occ in maps:
            lines = extract_lines(occ, params)
            p0, p1, support = _reference_lines(occ, params)
            flip = np.mod(np.arctan2(*(p1 - p0)[:, ::-1].T), 2 * np.pi) >= np.pi
            p0[flip], p1[flip] = p1[flip].copy(), p0[flip].copy()
            np.testing.assert_array_equal(lines.support, support)
            np.testing.assert_allclose(lines.p0, p0, rtol=0, atol=1e-9)
            np.testing.assert_allclose(lines.p1, p1, rtol=0, atol=1e-9)
            n_segments += len(lines)
    assert n_segments > 200


def _reference_counts(grid, window, theta, tx, ty, predictable):
    """The eight counts of :func:`score_transforms` from the sampled reference, cell by cell."""
    S = crop_window(grid, window)
    near = near_occupied(grid).astype(np.int8)
    Sn = crop_window(near, window, 0)
    out = []
    for th, x, y in zip(theta, tx, ty):
        C = sample_transformed(grid, window, th, x, y)
        Cn = sample_transformed(near, window, th, x, y)
        M = (S >= 0) & (C >= 0)
        g = (S < 0) & predictable & (C >= 0)
        out.append([((S == 1) & (C == 1) & M).sum(), ((S == 1) & M).sum(), ((C == 1) & M).sum(), M.sum(),
                    g.sum(), (g & (C == 1)).sum(), ((S == 1) & M & (Cn == 1)).sum(),
                    ((C == 1) & M & (Sn == 1)).sum()])
    return np.array(out, np.int64)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_score_kernel_equals_direct_sampling(seed):
    rng = np.random.default_rng(seed)
    grid = rng.choice(np.array([-1, 0, 1], np.int8), size=(70, 90), p=[0.35, 0.45, 0.2])
    win = (-5, 60, 30, 40)                          # partly outside the raster
    pred = rng.random((30, 40)) < 0.7
    th0 = rng.uniform(-math.pi, math.pi, 6)
    theta = np.concatenate([th0, np.repeat(th0[:2], 5)])   # runs of equal θ share the rotation
    # the window centre (79.5, 9.5) lands somewhere in the raster
    qx, qy = rng.uniform(10, 80, len(theta)), rng.uniform(5, 65, len(theta))
    tx = qx - (np.cos(theta) * 79.5 - np.sin(theta) * 9.5)
    ty = qy - (np.sin(theta) * 79.5 + np.cos(theta) * 9.5)
    tx[-3:] = np.round(tx[-3:]) - 0.5               # translations on the half-cell rounding edge
    theta[-3:] = 0.0
    want = _reference_counts(grid, win, theta, tx, ty, pred)
    assert np.array_equal(score_transforms(grid, win, theta, tx, ty, pred), want)
    # early stop: the rows kept are counted in full, the skipped ones cannot pass or win
    n_occ = int((crop_window(grid, win) == 1).sum())
    need_js = max(1, int(np.percentile(want[:, 1], 30)))
    psi = np.where(want[:, 1] + want[:, 2] > 0, 2.0 * want[:, 0] / np.maximum(want[:, 1] + want[:, 2], 1), 0.0)
    key = psi * 1e6 + want[:, 4] * 1e-3
    beat = float(np.percentile(key[want[:, 1] >= need_js], 50))
    counts, skipped = score_for_search(grid, win, theta, tx, ty, pred, need_js=need_js, beat_key=beat)
    assert np.array_equal(counts[~skipped], want[~skipped])
    assert ((want[skipped, 1] < need_js) | (key[skipped] < beat)).all()
    assert ((want[:, 1] < need_js) & skipped).any() and n_occ > 0
    # rows past the bound after the occupied cells but not with their final Ψ stop before the
    # unknown cells, with I, Σ J(S), Σ J(C̃) and the overlap counted in full
    n_pred = int(((crop_window(grid, win) < 0) & pred).sum())
    ub = np.where(want[:, 1] + want[:, 0] > 0, 2.0 * want[:, 0] / np.maximum(want[:, 1] + want[:, 0], 1), 0.0)
    second = skipped & (want[:, 1] >= need_js) & (ub * 1e6 + n_pred * 1e-3 >= beat)
    assert second.any() and np.array_equal(counts[second, :4], want[second, :4])
    # a key no transform reaches: every row stops after the occupied cells, where I and Σ J(S) are final
    counts, skipped = score_for_search(grid, win, theta, tx, ty, pred, beat_key=2e6)
    assert skipped.all() and np.array_equal(counts[:, :2], want[:, :2])
    # the best key itself is never skipped
    best = int(np.argmax(key))
    assert not score_for_search(grid, win, theta, tx, ty, pred, beat_key=float(key[best]))[1][best]


def test_register_with_early_stop_equals_full_counting(monkeypatch):
    walls, _ = _room_row([4.0, 4.0, 4.0])
    occ = _raster(walls, (110, 160))
    truth = np.where(occ, 1, 0).astype(np.int8)
    vps = [(x, 8.0) for x in np.arange(1.6, 11.0, 0.5)] + [(1.85, 6.2), (3.0, 4.5), (4.2, 3.0),
                                                          (5.85, 6.2), (7.0, 4.5)]
    tri = np.where(_visible(occ, vps), truth, -1).astype(np.int8)
    f = extract_features(tri == 1)
    xy = f.corners.xy
    config = RegistrationConfig(min_gain=100, min_shift=30)
    results = {}
    for mode in ("early stop", "full"):
        if mode == "full":
            def full(*args, need_js=0, beat_key=-math.inf, **kw):
                c = score_transforms(*args, **kw)
                return c, np.zeros(len(c), bool)
            monkeypatch.setattr(registration_module, "score_for_search", full)
        out = []
        for r0, c0 in ((20, 85), (20, 90), (15, 100), (30, 80)):
            win = (r0, c0, 60, 60)
            inwin = (xy[:, 0] >= c0) & (xy[:, 0] < c0 + 60) & (xy[:, 1] >= r0) & (xy[:, 1] < r0 + 60)
            pw = crop_window(predictable_unknown(tri, 100).astype(np.int8), win, 0).astype(bool)
            res = register(tri, win, f.corners.subset(inwin), f.corners, pw, config)
            out.append((res.transform, res.psi, res.counts.tolist(), res.n_candidates, res.n_valid))
        results[mode] = out
    assert results["early stop"] == results["full"]
    assert any(t is not None for t, *_ in results["full"])


def _agreement_reference(layer, tri):
    """HypothesisLayer.agreement_masks: whole-raster dilations."""
    return layer.agreement_masks(tri)


def _prune_reference(state, tri, wall_cells):
    """The drop mask of the former prune_disconnected: passable components and repeated dilations."""
    unk = tri < 0
    pfree = unk & (state == 0)
    passable = ((tri == 0) | pfree).astype(np.uint8)
    n, lab = cv2.connectedComponents(passable, connectivity=4)
    anchored = np.zeros(n, bool)
    anchored[np.unique(lab[tri == 0])] = True
    anchored[0] = False
    keep_space = anchored[lab]
    drop = pfree & ~keep_space
    pocc = unk & (state == 1)
    near = keep_space.copy()
    for _ in range(int(wall_cells)):
        near |= cv2.dilate(near.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & pocc
    return drop | (pocc & ~near)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_layer_kernels_equal_whole_raster_masks(seed):
    rng = np.random.default_rng(seed)
    shape = (40, 50)
    tri = rng.choice(np.array([-1, 0, 1], np.int8), size=shape, p=[0.55, 0.35, 0.1])
    tri[:, 20:23] = -1                              # an unknown band: components cut off from the free space
    for tol, graze, wall_cells in ((1, False, 2), (0, True, 0), (2, True, 3)):
        layer = HypothesisLayer(shape, VerificationConfig(tolerance=tol, grazing_guard=graze, min_cells=1))
        cells = rng.random(shape) < 0.5
        rr, cc = np.nonzero(cells & (tri < 0))
        states = rng.choice(np.array([0, 1], np.int8), len(rr), p=[0.7, 0.3])
        layer.add(tri, rr, cc, states, 0.9, None, (0, 0, 1, 1), (0, 0))
        # the observed map then reveals some of the predicted cells
        later = tri.copy()
        reveal = rng.random(shape) < 0.2
        later[reveal] = rng.choice(np.array([0, 1], np.int8), int(reveal.sum()))
        obs, agr = _agreement_reference(layer, later)
        h = layer.hypotheses[0]
        o2, a2 = agreement_at(later, layer.state, h.rows.astype(np.int64), h.cols.astype(np.int64), tol, graze)
        assert np.array_equal(o2, obs[h.rows, h.cols]) and np.array_equal(a2, agr[h.rows, h.cols])
        want = _prune_reference(layer.state, later, wall_cells)
        assert np.array_equal(prune_mask(later, layer.state, wall_cells), want)
        assert want.any() and (~want & (layer.state >= 0) & (later < 0)).any()
        assert layer.prune_disconnected(later, wall_cells) == int(want.sum())


def _frontiers_reference(tri, min_size, predictable, include_occupied=False):
    """The former find_frontiers: OpenCV connected components with stats."""
    unk = (tri < 0) if predictable is None else predictable
    near = cv2.dilate(unk.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3)),
                      borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    fm = (near & ((tri == 0) | (include_occupied & (tri == 1)))).astype(np.uint8)
    n, lab, stats, cent = cv2.connectedComponentsWithStats(fm, connectivity=8)
    out = []
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] < min_size:
            continue
        rr, cc = np.nonzero(lab == k)
        rc = np.stack([rr, cc], -1)
        c = np.array([cent[k, 1], cent[k, 0]])
        i = int(np.argmin(((rc - c) ** 2).sum(1)))
        out.append((rc, c, (int(rc[i, 0]), int(rc[i, 1]))))
    out.sort(key=lambda f: -len(f[0]))
    return out


def _predictable_reference(tri, min_area):
    unk = cv2.morphologyEx((tri < 0).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8),
                           borderType=cv2.BORDER_CONSTANT, borderValue=1)
    if min_area <= 1:
        return unk.astype(bool)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(unk, connectivity=4)
    big = stats[:, cv2.CC_STAT_AREA] >= min_area
    big[0] = False
    return big[lab]


def test_frontier_kernels_equal_opencv_stats():
    """Also on maps inside a margin of unknown cells (the known cells' bounding box is then where
    the work is done, with the ring around it counted in full), touching the raster's edges or not,
    with components smaller and larger than the ring."""
    maps = _exploration(n_maps=5)
    rng = np.random.default_rng(0)
    maps.append(rng.choice(np.array([-1, 0, 1], np.int8), size=(60, 80), p=[0.4, 0.5, 0.1]))
    maps += [np.pad(maps[k], pad, constant_values=-1) for k in (2, 5)
             for pad in (((6, 6), (6, 6)), ((0, 6), (6, 6)), ((1, 2), (3, 4)), ((6, 0), (6, 1)), ((4, 4), (4, 4)))]
    lone = np.full((40, 40), -1, np.int8)
    lone[20, 20] = 0                                 # one known cell: the ring is nearly everything
    maps.append(lone)
    for tri in maps:
        for min_area in (1, 20, 100, 1500, 10 ** 6):
            pu = predictable_unknown(tri, min_area)
            assert np.array_equal(pu, _predictable_reference(tri, min_area))
            for inc in (False, True):
                got = find_frontiers(tri, 3, pu, inc)
                want = _frontiers_reference(tri, 3, pu, inc)
                assert len(got) == len(want)
                for f, (rc, c, t) in zip(got, want):
                    assert np.array_equal(f.cells, rc) and np.array_equal(f.centroid, c) and f.target == t
