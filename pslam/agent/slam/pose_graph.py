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
  equations ``(H + lambda diag H) dx = -b`` (an LDLᵀ factorisation of its upper triangle, QDLDL,
  with the ordering and symbolic analysis done once per :meth:`PoseGraph.optimize` call: the
  pattern does not change while the edges do not; the blocks of ``H`` assembled by a compiled
  kernel into that pattern). Node 0 (or any node in ``fixed``) is held fixed: it anchors the gauge freedom, so the
  map frame stays the frame of the first scan. A wrong closure has a large ``s`` and a small
  weight ``rho'(s)``; :meth:`PoseGraph.outliers` names the loop edges left with a large error.

Why not GTSAM: the problem has one variable type and one factor type, a few thousand nodes; the
assembly below and QDLDL (a small LDLᵀ library, OSQP's) solve an iteration of the Intel lab's
900-node graph in about a millisecond. SuperLU (``scipy.sparse.linalg.spsolve``) took ~5 ms a
solve there, most of it the ordering and symbolic work redone every time.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import qdldl
import scipy.sparse as sp
from numba import njit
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
        if nv == 0:
            return {"iterations": 0, "initial_cost": cost0, "final_cost": cost0}
        lam = c.initial_damping
        system = NormalSystem(ii, J, col, nv)
        it = 0
        while it < iters:
            it += 1
            cost = self._robust_cost(chi2, kind, scale)
            W = Om * self._robust_weights(chi2, kind, scale)[:, None, None]
            b = system.assemble(A, B, W, e)
            improved = False
            for _ in range(8):
                dx = system.solve(lam, b)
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


class NormalSystem:
    """The normal equations ``H dx = -b`` of one :meth:`PoseGraph.optimize` call (its edges fixed):
    the upper triangle of ``H`` in compressed-column form, its pattern (from the edges' node
    pairs; ``col``: each node's variable index, -1 when fixed; ``nv`` variables) found once, then
    filled by :meth:`assemble` and factorised (LDLᵀ) by :meth:`solve` every iteration."""

    def __init__(self, ii, jj, col, nv: int):
        self.blocks = _blocks(ii, jj, col)
        _, _, _, ca, cc = self.blocks
        rows = (3 * ca[:, None, None] + np.arange(3)[None, :, None] + np.zeros(3, np.int64)).ravel()
        cols = (3 * cc[:, None, None] + np.zeros((1, 3, 1), np.int64) + np.arange(3)).ravel()
        diag = np.arange(nv)
        r = np.concatenate([rows, diag])
        c = np.concatenate([cols, diag])
        upper = r <= c
        key = c[upper] * nv + r[upper]                 # column-major order of the upper triangle
        uniq, inv = np.unique(key, return_inverse=True)
        self.slots = np.full(len(r), -1, np.int64)
        self.slots[np.flatnonzero(upper)] = inv
        self.diag_slots = self.slots[len(rows):]
        self.slots = self.slots[:len(rows)]
        self.indices = (uniq % nv).astype(np.int32)
        self.indptr = np.searchsorted(uniq // nv, np.arange(nv + 1)).astype(np.int32)
        self.nv = nv
        self.data = np.zeros(len(uniq))
        self._solver = None

    def assemble(self, A, B, W, e) -> np.ndarray:
        """Fill ``H = sum J^T W J`` (Jacobians ``A``, ``B`` ``(E, 3, 3)`` of the edges' two nodes,
        weighted information ``W``, errors ``e``); returns ``b = sum J^T W e``."""
        self.data[:] = 0.0
        b = np.zeros(self.nv)
        _assemble_kernel(*self.blocks, A, B, W, e, self.slots, self.data, b)
        return b

    def solve(self, lam: float, b: np.ndarray) -> np.ndarray:
        """``dx`` of ``(H + diag(lam · diag H + 1e-12)) dx = -b``."""
        data = self.data.copy()
        data[self.diag_slots] += lam * self.data[self.diag_slots] + 1e-12
        M = sp.csc_matrix((data, self.indices, self.indptr), shape=(self.nv, self.nv))
        try:
            if self._solver is None:
                self._solver = qdldl.Solver(M, upper=True)
            else:
                self._solver.update(M, upper=True)
            return self._solver.solve(-b)
        except RuntimeError:                 # a zero pivot: LU with pivoting on the full matrix
            self._solver = None
            full = M + sp.triu(M, 1, format="csc").T
            return spsolve(full.tocsc(), -b)


def _blocks(ii, jj, col):
    """The 3 × 3 blocks of ``H``'s upper triangle in the order :func:`_assemble_kernel` fills them:
    the blocks (i, i), (i, j), (j, i), (j, j) of every edge, those with both nodes free and not
    wholly below the diagonal. Returns ``(edge, a, c, ca, cc)``: the edge, which of its nodes gives
    the block's rows (``a``: 0 = i, 1 = j) and columns (``c``), and those nodes' variable indices."""
    E = len(ii)
    nodes = np.stack([ii, jj])                         # (2, E)
    a, c = np.repeat([0, 0, 1, 1], E), np.repeat([0, 1, 0, 1], E)
    edge = np.tile(np.arange(E), 4)
    ca, cc = col[nodes[a, edge]], col[nodes[c, edge]]
    keep = (ca >= 0) & (ca <= cc)
    return edge[keep], a[keep], c[keep], ca[keep], cc[keep]


@njit(cache=True, nogil=True)
def _assemble_kernel(edge, a, c, ca, cc, A, B, W, e, slots, data, b):
    """``data[slots] += J_a^T W J_c`` for the blocks of :func:`_blocks` (row-major; slot -1: below
    the diagonal, not stored), and ``b += J_a^T W e`` once per free node of every edge (its
    ``(a, a)`` block)."""
    JtW = np.empty((3, 3))
    pos = 0
    for m in range(edge.shape[0]):
        k = edge[m]
        Ja = A[k] if a[m] == 0 else B[k]
        Jb = A[k] if c[m] == 0 else B[k]
        for p in range(3):
            for q in range(3):
                s = 0.0
                for t in range(3):
                    s += Ja[t, p] * W[k, t, q]
                JtW[p, q] = s
        if a[m] == c[m]:                      # the node's own block: its share of b
            for p in range(3):
                g = 0.0
                for q in range(3):
                    g += JtW[p, q] * e[k, q]
                b[3 * ca[m] + p] += g
        for p in range(3):
            for q in range(3):
                slot = slots[pos]
                pos += 1
                if slot < 0:
                    continue
                s = 0.0
                for t in range(3):
                    s += JtW[p, t] * Jb[t, q]
                data[slot] += s
