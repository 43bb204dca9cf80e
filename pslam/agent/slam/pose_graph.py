"""A sparse SE(2) pose graph optimised by Levenberg-Marquardt (the back end of graph SLAM).

Formulation (Grisetti, Kümmerle, Stachniss, Burgard, "A tutorial on graph-based SLAM", IEEE ITS
Magazine 2010; the same least-squares problem Cartographer's global SLAM solves, Hess et al.,
"Real-time loop closure in 2D LIDAR SLAM", ICRA 2016):

* **Nodes** ``x_i = (x, y, theta)``: poses of the laser in the map frame (metres, radians).
* **Edges** ``(i, j, z_ij, Omega_ij)``: a measured relative pose ``z_ij = x_i^-1 ⊕ x_j`` (``x_j``
  expressed in ``x_i``'s frame) with a 3 x 3 information matrix ``Omega_ij`` (units 1/m², 1/(m rad),
  1/rad²). Sequential edges come from the front end (the RBPF's increments), loop edges from scan
  matching against old submaps (:mod:`pslam.agent.slam.loop_closure`).
* **Error** ``e_ij = t2v(z_ij^-1 ⊕ (x_i^-1 ⊕ x_j))``, i.e. (tutorial eq. 30)

      e_xy    = R_z^T (R_i^T (t_j - t_i) - t_z),      e_theta = wrap(theta_j - theta_i - theta_z)

  with the analytic Jacobians ``A_ij = de/dx_i``, ``B_ij = de/dx_j`` (tutorial eqs. 32-33).
* **Objective** ``sum_ij rho(e_ij^T Omega_ij e_ij)``: plain squares for sequential edges and a robust
  kernel ``rho`` on loop edges (``"cauchy"``: ``c² log(1 + s / c²)``, or ``"huber"``), minimised by
  iteratively reweighted Gauss-Newton with Levenberg-Marquardt damping on the sparse normal
  equations ``(H + lambda diag H) dx = -b`` (``scipy.sparse``, SuperLU via ``spsolve``; no
  CHOLMOD). Node 0 (or any node in ``fixed``) is held fixed: it anchors the gauge freedom, so the
  map frame stays the frame of the first scan. A wrong closure has a large ``s`` and a small
  weight ``rho'(s)``; :meth:`PoseGraph.outliers` names the loop edges left with a large error.

Why scipy and not GTSAM: the problem has one variable type and one factor type, a few thousand
nodes; the vectorised assembly below solves a 5,000-node graph in tens of milliseconds without a
compiled dependency that must match the platform.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from pslam.core.geometry import wrap_angle

SEQUENTIAL, LOOP = 0, 1


@dataclass(frozen=True)
class GraphConfig:
    """``kernel``: robust kernel on loop edges (``"cauchy"``, ``"huber"`` or ``"none"``) with scale
    ``kernel_scale`` (in units of the Mahalanobis distance sqrt(e^T Omega e)), reached from a larger
    scale by dividing by ``anneal_factor`` per iteration (see :meth:`PoseGraph.optimize`);
    ``max_iterations`` of LM, stopping when the step is below ``tolerance`` (m / rad); ``outlier_chi2``: a loop edge
    whose ``e^T Omega e`` exceeds this after optimisation is reported by :meth:`PoseGraph.outliers`
    (16.3 = the 99.9 % quantile of chi² with 3 degrees of freedom)."""

    kernel: str = "cauchy"
    kernel_scale: float = 3.0
    max_iterations: int = 12
    tolerance: float = 1e-4
    initial_damping: float = 1e-4
    anneal_factor: float = 3.0
    outlier_chi2: float = 16.3

    def __post_init__(self):
        if self.kernel not in ("cauchy", "huber", "none"):
            raise ValueError(f"kernel must be 'cauchy', 'huber' or 'none', got {self.kernel!r}")


class PoseGraph:
    """Nodes (poses) and edges (relative-pose constraints); :meth:`optimize` moves the nodes."""

    def __init__(self, config: GraphConfig | None = None):
        self.config = config or GraphConfig()
        self._poses = np.zeros((256, 3))
        self.n_nodes = 0
        self._i: list[int] = []
        self._j: list[int] = []
        self._z: list[np.ndarray] = []
        self._info: list[np.ndarray] = []
        self._kind: list[int] = []
        self.fixed: set[int] = {0}

    # ---------------------------------------------------------------- building
    @property
    def poses(self) -> np.ndarray:
        """``(n_nodes, 3)`` view of the node poses (map frame, m / rad)."""
        return self._poses[:self.n_nodes]

    def add_node(self, pose) -> int:
        """Add a node at ``pose`` (initial guess); returns its index."""
        if self.n_nodes == len(self._poses):
            self._poses = np.resize(self._poses, (2 * len(self._poses), 3))
        self._poses[self.n_nodes] = np.asarray(pose, float).reshape(3)
        self.n_nodes += 1
        return self.n_nodes - 1

    def add_edge(self, i: int, j: int, z_ij, information, kind: int = SEQUENTIAL) -> int:
        """Constrain ``x_i^-1 ⊕ x_j`` to ``z_ij`` with ``information`` (3 x 3); returns the edge id."""
        if not (0 <= i < self.n_nodes and 0 <= j < self.n_nodes) or i == j:
            raise ValueError(f"edge ({i}, {j}) needs two distinct existing nodes (have {self.n_nodes})")
        self._i.append(int(i))
        self._j.append(int(j))
        self._z.append(np.asarray(z_ij, float).reshape(3))
        self._info.append(np.asarray(information, float).reshape(3, 3))
        self._kind.append(int(kind))
        return len(self._i) - 1

    @property
    def n_edges(self) -> int:
        return len(self._i)

    def loop_edges(self) -> np.ndarray:
        """Ids of the loop edges."""
        return np.nonzero(np.asarray(self._kind, int) == LOOP)[0]

    def remove_edges(self, ids) -> None:
        """Drop the edges ``ids`` (e.g. rejected closures)."""
        drop = set(int(k) for k in np.atleast_1d(ids))
        keep = [k for k in range(self.n_edges) if k not in drop]
        for name in ("_i", "_j", "_z", "_info", "_kind"):
            lst = getattr(self, name)
            setattr(self, name, [lst[k] for k in keep])

    # ---------------------------------------------------------------- errors
    def _arrays(self):
        return (np.asarray(self._i, np.int64), np.asarray(self._j, np.int64), np.array(self._z).reshape(-1, 3),
                np.array(self._info).reshape(-1, 3, 3), np.asarray(self._kind, np.int64))

    @staticmethod
    def _errors(x, ii, J, Z, want_jac: bool):
        """Errors ``(E, 3)`` and, with ``want_jac``, Jacobians ``A, B`` ``(E, 3, 3)`` (tutorial eq. 30-33)."""
        xi, xj = x[ii], x[J]
        ci, si = np.cos(xi[:, 2]), np.sin(xi[:, 2])
        cz, sz = np.cos(Z[:, 2]), np.sin(Z[:, 2])
        dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
        lx, ly = ci * dx + si * dy, -si * dx + ci * dy          # R_i^T (t_j - t_i)
        ux, uy = lx - Z[:, 0], ly - Z[:, 1]
        e = np.stack([cz * ux + sz * uy, -sz * ux + cz * uy, wrap_angle(xj[:, 2] - xi[:, 2] - Z[:, 2])], 1)
        if not want_jac:
            return e, None, None
        E = len(ii)
        # R_z^T R_i^T = rotation by -(theta_i + theta_z)
        a = xi[:, 2] + Z[:, 2]
        ca, sa = np.cos(a), np.sin(a)
        B = np.zeros((E, 3, 3))
        B[:, 0, 0], B[:, 0, 1], B[:, 1, 0], B[:, 1, 1] = ca, sa, -sa, ca
        B[:, 2, 2] = 1.0
        A = -B
        # d/dtheta_i of R_z^T R_i^T (t_j - t_i) = R_z^T dR_i^T (t_j - t_i), dR_i^T d = (ly, -lx)
        A[:, 0, 2] = cz * ly - sz * lx
        A[:, 1, 2] = -sz * ly - cz * lx
        return e, A, B

    def _robust_weights(self, chi2: np.ndarray, kind: np.ndarray, scale: float) -> np.ndarray:
        """IRLS weights ``rho'(s)`` for ``s = e^T Omega e``; 1 for sequential edges."""
        kernel = self.config.kernel
        w = np.ones_like(chi2)
        loop = kind == LOOP
        if kernel == "cauchy":
            w[loop] = 1.0 / (1.0 + chi2[loop] / scale ** 2)
        elif kernel == "huber":
            r = np.sqrt(chi2[loop])
            w[loop] = np.where(r <= scale, 1.0, scale / np.maximum(r, 1e-12))
        return w

    def _robust_cost(self, chi2: np.ndarray, kind: np.ndarray, scale: float | None = None) -> float:
        kernel = self.config.kernel
        scale = self.config.kernel_scale if scale is None else scale
        k2 = scale ** 2
        rho = chi2.copy()
        loop = kind == LOOP
        if kernel == "cauchy":
            rho[loop] = k2 * np.log1p(chi2[loop] / k2)
        elif kernel == "huber":
            r = np.sqrt(chi2[loop])
            rho[loop] = np.where(r <= scale, chi2[loop], 2 * scale * r - k2)
        return float(rho.sum())

    def chi2(self) -> np.ndarray:
        """``e^T Omega e`` of every edge at the current poses."""
        if self.n_edges == 0:
            return np.zeros(0)
        ii, J, Z, Om, _ = self._arrays()
        e, _, _ = self._errors(self.poses, ii, J, Z, False)
        return np.einsum("ei,eij,ej->e", e, Om, e)

    def cost(self) -> float:
        """The robust objective at the current poses."""
        if self.n_edges == 0:
            return 0.0
        return self._robust_cost(self.chi2(), np.asarray(self._kind, np.int64))

    def outliers(self) -> np.ndarray:
        """Ids of loop edges with ``e^T Omega e > outlier_chi2`` at the current poses."""
        loop = self.loop_edges()
        return loop[self.chi2()[loop] > self.config.outlier_chi2]

    # ---------------------------------------------------------------- optimisation
    def optimize(self, max_iterations: int | None = None) -> dict:
        """Levenberg-Marquardt with IRLS robust weights; updates :attr:`poses` in place. Returns
        ``{"iterations", "initial_cost", "final_cost"}``.

        Graduated robustness: the kernel scale starts at the largest loop-edge Mahalanobis
        distance (every closure counts fully, so a long loop whose drift is metres is pulled shut
        instead of being down-weighted as an outlier from the start) and shrinks by
        ``anneal_factor`` per LM iteration down to ``kernel_scale``; a closure that contradicts
        the others then ends with a large residual and a weight near 0 (the idea of graduated
        non-convexity, Yang et al. 2020, with the kernels above)."""
        c = self.config
        n = self.n_nodes
        iters = c.max_iterations if max_iterations is None else int(max_iterations)
        if self.n_edges == 0 or n < 2:
            return {"iterations": 0, "initial_cost": 0.0, "final_cost": 0.0}
        ii, J, Z, Om, kind = self._arrays()
        free = np.ones(n, bool)
        free[[k for k in self.fixed if k < n]] = False
        col = np.full(n, -1, np.int64)
        col[free] = np.arange(int(free.sum()))
        nv = 3 * int(free.sum())
        x = self.poses.copy()
        e, A, B = self._errors(x, ii, J, Z, True)
        chi2 = np.einsum("ei,eij,ej->e", e, Om, e)
        cost0 = self._robust_cost(chi2, kind)
        loop = kind == LOOP
        scale = c.kernel_scale
        if c.kernel != "none" and loop.any():
            scale = max(c.kernel_scale, float(np.sqrt(chi2[loop].max())))
        lam = c.initial_damping
        it = 0
        while it < iters:
            it += 1
            cost = self._robust_cost(chi2, kind, scale)
            W = Om * self._robust_weights(chi2, kind, scale)[:, None, None]
            H, b = _normal_equations(ii, J, A, B, W, e, col, nv)
            diag = H.diagonal()
            improved = False
            for _ in range(8):
                Hd = H + sp.diags(lam * diag + 1e-12, format="csc")
                dx = spsolve(Hd, -b)
                xn = x.copy()
                xn[free] += dx.reshape(-1, 3)
                xn[:, 2] = wrap_angle(xn[:, 2])
                en, An, Bn = self._errors(xn, ii, J, Z, True)
                chi2n = np.einsum("ei,eij,ej->e", en, Om, en)
                if self._robust_cost(chi2n, kind, scale) <= cost:
                    x, e, A, B, chi2 = xn, en, An, Bn, chi2n
                    lam = max(lam / 3.0, 1e-9)
                    improved = True
                    break
                lam *= 4.0
            annealing = scale > c.kernel_scale
            scale = max(c.kernel_scale, scale / c.anneal_factor)
            if not annealing and (not improved or np.max(np.abs(dx)) < c.tolerance):
                break
        self._poses[:n] = x
        return {"iterations": it, "initial_cost": cost0, "final_cost": self._robust_cost(chi2, kind)}


def _normal_equations(ii, J, A, B, W, e, col, nv):
    """Sparse ``H = sum J^T W J`` and dense ``b = sum J^T W e`` over the free variables."""
    blocks = ((ii, A), (J, B))
    rows, cols, vals = [], [], []
    b = np.zeros(nv)
    for na, Ja in blocks:
        ca = col[na]
        JaT_W = np.matmul(Ja.transpose(0, 2, 1), W)
        g = np.matmul(JaT_W, e[:, :, None])[:, :, 0]          # J_a^T W e
        ok = ca >= 0
        np.add.at(b, (3 * ca[ok, None] + np.arange(3)).ravel(), g[ok].ravel())
        for nb, Jb in blocks:
            cb = col[nb]
            m = ok & (cb >= 0)
            blk = np.matmul(JaT_W[m], Jb[m])
            r = 3 * ca[m, None, None] + np.arange(3)[None, :, None]
            q = 3 * cb[m, None, None] + np.arange(3)[None, None, :]
            rows.append(np.broadcast_to(r, blk.shape).ravel())
            cols.append(np.broadcast_to(q, blk.shape).ravel())
            vals.append(blk.ravel())
    H = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(nv, nv)).tocsc()
    return H, b
