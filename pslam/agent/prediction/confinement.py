"""Confinement of a prediction to the space its frontier opens into (step 4 of the P-SLAM predictor).

A registration (or the network) fills a whole target window; :func:`confine_to_space` keeps the
part that belongs to the room or corridor the frontier looks into, so that a match of one room
does not also paint the corridor or rooms behind the reference's doors (see
:class:`~pslam.agent.prediction.config.PredictorConfig` ``confine`` / ``wall_cells`` /
``door_m``). Rasters are the window's ``(h, w)`` cells.
"""
from __future__ import annotations

import cv2
import numpy as np


def confine_to_space(fill, ref, known_free, seeds, wall_cells: int, door_cells: int, barrier=None) -> np.ndarray:
    """The part of ``fill`` that belongs to the space the frontier opens into.

    Passable cells = predicted free (``fill & ref == 0``) or known free. Eroding them with a
    disk of ``door_cells`` diameter D leaves the *cores* of spaces wider than D, separated at
    openings narrower than D (doors); every passable cell then joins the core it is reached from
    first when all cores grow together one 8-neighbour step at a time, for ``D/2 + 1`` steps (a
    geodesic Voronoi split: a room's corners are ``D/2`` Chebyshev steps from its core and are
    kept, while cells beyond a door are more than ``D/2`` steps away, so a stretch of corridor
    with no core of its own — cut by the window's edge — is not absorbed through the door).
    The space is the core region(s) containing the frontier ``seeds``. The prediction keeps the
    space's predicted-free cells plus the predicted-occupied cells within ``wall_cells``
    (geodesic 8-neighbour steps) of them (its walls). ``barrier``: cells that count as walls here
    (:func:`~pslam.agent.prediction.outline.gap_barriers`), so nothing is kept beyond them.
    """
    pfree = fill & (ref == 0)
    passable = pfree | known_free
    if barrier is not None:
        passable = passable & ~barrier
        pfree = pfree & ~barrier
    passable = passable.astype(np.uint8)
    if door_cells > 1:
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (door_cells, door_cells))
        core = cv2.erode(passable, disk, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        n, lab = cv2.connectedComponents(core, connectivity=4)
        lab = lab.astype(np.uint16)
        pb = passable.astype(bool)
        k3 = np.ones((3, 3), np.uint8)
        for _ in range(door_cells // 2 + 1):   # grow every core over the passable cells, D/2 + 1 steps
            grown = cv2.dilate(lab, k3)
            new = (lab == 0) & pb & (grown > 0)
            if not new.any():
                break
            lab[new] = grown[new]
        hit = np.unique(lab[seeds & pb])
        space = np.isin(lab, hit[hit > 0])
    else:
        n, lab = cv2.connectedComponents(passable, connectivity=4)
        hit = np.unique(lab[seeds & passable.astype(bool)])
        space = np.isin(lab, hit[hit > 0])
    region = space & pfree
    occ = fill & (ref == 1)
    k3 = np.ones((3, 3), np.uint8)
    grown = region
    for _ in range(int(wall_cells)):      # geodesic dilation into the walls (a few steps)
        grown = grown | (cv2.dilate(grown.astype(np.uint8), k3).astype(bool) & occ)
    return grown
