"""Sampling steps of the RBPF's proposal (:mod:`pslam.agent.slam.rbpf`): a draw from the improved
proposal's Gaussian around a scan match (Grisetti et al. 2007) and a motion-model sample carried
onto the particles' predictions. Poses ``(x, y, theta)`` in the map frame, metres / radians."""
from __future__ import annotations

import math

import numpy as np

from pslam.core.geometry import wrap_angle


def draw_around(poses: np.ndarray, hessians: np.ndarray, z: np.ndarray, scale: float) -> np.ndarray:
    """Draws ``poses + scale · L z`` (``L L^T = H^-1`` of each particle's ``hessians``, ``z`` standard
    normal ``(n, 3)``): N(match, scale² H^-1), the Gaussian approximation of the improved proposal,
    batched over particles; a draw is clipped to 0.1 m / 0.03 rad from its match."""
    k = scale
    if k <= 0:
        return poses.copy()
    H = hessians + 1e-9 * np.eye(3)
    try:
        L = np.linalg.cholesky(np.linalg.inv(H))
    except np.linalg.LinAlgError:
        L = np.zeros_like(H)
        for i in range(len(H)):
            try:
                L[i] = np.linalg.cholesky(np.linalg.inv(H[i]))
            except np.linalg.LinAlgError:
                pass
    d = k * np.einsum("nij,nj->ni", L, z)
    d[:, :2] = np.clip(d[:, :2], -0.1, 0.1)
    d[:, 2] = np.clip(d[:, 2], -0.03, 0.03)
    out = poses + d
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def perturb(pred: np.ndarray, noisy: np.ndarray, clean: np.ndarray) -> np.ndarray:
    """Apply to the predictions ``pred`` ``(n, 3)`` the difference between the noisy relative
    increments ``noisy`` ``(n, 3)`` (motion-model samples) and the clean one ``clean`` ``(3,)``."""
    # error of each noisy increment relative to the clean one, in the clean end frame
    c, s = math.cos(clean[2]), math.sin(clean[2])
    ex, ey = noisy[:, 0] - clean[0], noisy[:, 1] - clean[1]
    lx, ly = c * ex + s * ey, -s * ex + c * ey
    eth = wrap_angle(noisy[:, 2] - clean[2])
    out = pred.copy()
    cp, sp = np.cos(pred[:, 2]), np.sin(pred[:, 2])
    out[:, 0] += cp * lx - sp * ly
    out[:, 1] += sp * lx + cp * ly
    out[:, 2] = wrap_angle(pred[:, 2] + eth)
    return out
