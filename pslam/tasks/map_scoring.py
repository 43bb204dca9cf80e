"""The scored rasters of the exploration envs' map-accuracy reward: the ground truth on the
evaluation raster (:func:`scored_truth`), the map image of the observation's channels
(:func:`map_layers`) and the one-pass window update of the per-cell bookkeeping
(:func:`window_kernel`) that keeps :class:`~pslam.tasks.explore_env.PSlamExploreEnv`'s step cost
independent of the map's size. Rasters are ``[row, col]`` of the evaluation (prediction) raster."""
from __future__ import annotations

import cv2
import numpy as np
from numba import njit

from pslam.core.geometry import GridSpec, Pose2D


def scored_truth(world, spec: GridSpec, start_pose, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """``(truth, reachable)``: walls (1), building floor (0), don't-care (-1) (int8), and the floor
    the robot (``radius`` m) can reach from ``start_pose`` (bool).

    Floor: the non-wall cells enclosed by walls (not connected to the raster's border) and
    every cell of the reachable floor (a map made from a log has gaps through which its floor
    connects to the border); all non-wall cells when nothing is enclosed. Don't-care: the rest,
    and the unknown cells of an imported map (``World.known``), which the reachable floor
    never enters. So every reachable cell is scored floor."""
    occ, _ = world.occupancy_raster(spec=spec)
    n, labels = cv2.connectedComponents((~occ).astype(np.uint8), connectivity=4)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    is_outside = np.zeros(n, np.int8)                # per component label (a lookup, not np.isin)
    is_outside[border[border > 0]] = -1
    truth = is_outside[labels]                       # -1 outside, 0 enclosed; the walls' label 0 maps to 0
    del labels
    truth[occ] = 1
    if not (truth == 0).any():                       # no closed building: all non-wall cells count
        truth[truth < 0] = 0
    reachable, _ = world.reachable_floor(spec=spec, radius=radius, start=Pose2D.from_array(start_pose))
    truth[reachable] = 0
    truth[~world.known_raster(spec)] = -1
    return truth, reachable


def map_layers(observed, predicted) -> np.ndarray:
    """The (H, W, 4) uint8 map image (0/255) of :data:`~pslam.tasks.explore_env.MAP_CHANNELS`, the
    egocentric crop's source."""
    layers = np.stack([observed == 1, (observed < 0) & (predicted < 0),
                       (observed < 0) & (predicted == 1), (observed < 0) & (predicted == 0)], -1)
    return layers.astype(np.uint8) * 255


@njit(cache=True)
def window_kernel(r0, r1, c0, c1, obs, pred, old_obs, old_pred, truth, evaluated, reachable, correct, wrong,
                 first_pred, scored, img, coverage_only):
    """One pass of :meth:`~pslam.tasks.explore_env.PSlamExploreEnv._score` over the window ``[r0:r1, c0:c1]`` of the
    rasters: updates ``correct``, ``wrong``, ``first_pred``, ``scored`` and the map image ``img`` in
    place, and copies the new maps into ``old_obs`` / ``old_pred``; returns the newly correct and
    wrong cells, the hits and the cells first scored, and the changes of the seven counts of
    ``PSlamExploreEnv._counts`` (from the old and the new maps).
    Cells whose maps did not change are skipped: the previous call (this one or the full
    recomputation) left them in the state this one would compute."""
    out = np.zeros(11, np.int64)
    for r in range(r0, r1):
        for c in range(c0, c1):
            o = obs[r, c]
            p = pred[r, c]
            oo = old_obs[r, c]
            op = old_pred[r, c]
            if o == oo and p == op:       # as the previous call left it: nothing of the cell can change
                continue
            t = truth[r, c]
            ev = evaluated[r, c]
            st = o if o >= 0 else p
            if coverage_only:
                cor = ev and o >= 0
                wr = False
            else:
                cor = ev and st == t
                wr = ev and st >= 0 and st != t
            if cor and not correct[r, c]:
                out[0] += 1
            if wr and not wrong[r, c]:
                out[1] += 1
            correct[r, c] = cor
            wrong[r, c] = wr
            fp = first_pred[r, c]
            if p >= 0 and fp < 0 and o < 0:
                first_pred[r, c] = p
            elif o >= 0 and fp >= 0 and not scored[r, c]:
                out[3] += 1
                if o == fp:
                    out[2] += 1
                scored[r, c] = True
            ost = oo if oo >= 0 else op
            re = reachable[r, c]
            out[4] += (re and st >= 0) - (re and ost >= 0)
            out[5] += (re and o >= 0) - (re and oo >= 0)
            out[6] += (re and st == t) - (re and ost == t)
            out[7] += (o >= 0) - (oo >= 0)
            out[8] += (o < 0 and p >= 0) - (oo < 0 and op >= 0)
            out[9] += (ev and o >= 0) - (ev and oo >= 0)
            out[10] += (ev and o < 0 and p >= 0) - (ev and oo < 0 and op >= 0)
            img[r, c, 0] = 255 if o == 1 else 0
            img[r, c, 1] = 255 if (o < 0 and p < 0) else 0
            img[r, c, 2] = 255 if (o < 0 and p == 1) else 0
            img[r, c, 3] = 255 if (o < 0 and p == 0) else 0
            old_obs[r, c] = o
            old_pred[r, c] = p
    return out
