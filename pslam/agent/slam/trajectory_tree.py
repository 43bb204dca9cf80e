"""The particle filter's trajectory tree (:class:`TrajectoryTree`)."""
from __future__ import annotations

import numpy as np


class TrajectoryTree:
    """The particles' trajectories as one tree: append-only poses (x, y, θ in the map frame) with
    parent links (index -1 = root) and the filter step of each node.

    Particles that share an ancestor share its nodes (as GMapping's trajectory tree does), so N
    particles × T steps cost far less than N·T poses; :meth:`compact` drops the branches no living
    particle descends from after resampling.
    """

    def __init__(self):
        self.pose = np.zeros((1024, 3))
        self.parent = np.full(1024, -1, np.int64)
        self.step = np.zeros(1024, np.int64)
        self.n = 0

    def add(self, poses: np.ndarray, parents: np.ndarray, step: int) -> np.ndarray:
        k = len(poses)
        while self.n + k > len(self.parent):
            m = len(self.parent) * 2
            self.pose = np.resize(self.pose, (m, 3))
            self.parent = np.resize(self.parent, m)
            self.step = np.resize(self.step, m)
        ids = np.arange(self.n, self.n + k)
        self.pose[ids] = poses
        self.parent[ids] = parents
        self.step[ids] = step
        self.n += k
        return ids

    def path(self, leaf: int) -> tuple[np.ndarray, np.ndarray]:
        """(steps, poses) from the root to ``leaf``."""
        ids = []
        i = int(leaf)
        while i >= 0:
            ids.append(i)
            i = int(self.parent[i])
        ids = np.array(ids[::-1], np.int64)
        return self.step[ids], self.pose[ids]

    def compact(self, leaves: np.ndarray) -> np.ndarray:
        """Drop nodes no leaf descends from; returns the new ids of ``leaves``."""
        keep = np.zeros(self.n, bool)
        frontier = np.unique(leaves)
        while len(frontier):
            frontier = frontier[~keep[frontier]]
            keep[frontier] = True
            frontier = self.parent[frontier]
            frontier = np.unique(frontier[frontier >= 0])
        new_id = np.cumsum(keep) - 1
        idx = np.nonzero(keep)[0]
        par = self.parent[idx]
        par = np.where(par >= 0, new_id[np.maximum(par, 0)], -1)
        m = max(1024, 2 * len(idx))
        pose = np.zeros((m, 3))
        pose[:len(idx)] = self.pose[idx]
        parent = np.full(m, -1, np.int64)
        parent[:len(idx)] = par
        step = np.zeros(m, np.int64)
        step[:len(idx)] = self.step[idx]
        self.pose, self.parent, self.step, self.n = pose, parent, step, len(idx)
        return new_id[leaves]
