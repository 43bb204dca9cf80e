"""Pose graph: a drifted square closed by one loop edge; one wrong loop edge ignored by the kernel."""
import numpy as np
import pytest

from pslam.agent.slam.pose_graph import LOOP, GraphConfig, PoseGraph
from pslam.core.geometry import compose, relative_pose, wrap_angle


def _square(rng, sd):
    truth = [np.zeros(3)]
    for _ in range(4):
        for _ in range(20):
            truth.append(compose(truth[-1], np.array([0.5, 0.0, 0.0])))
        truth[-1] = compose(truth[-1], np.array([0.0, 0.0, np.pi / 2]))
    truth = np.array(truth)
    g = PoseGraph(GraphConfig(kernel="cauchy"))
    est = truth[0].copy()
    g.add_node(est)
    for k in range(1, len(truth)):
        z = relative_pose(truth[k - 1], truth[k]) + rng.standard_normal(3) * sd
        est = compose(est, z)
        g.add_node(est)
        g.add_edge(k - 1, k, z, np.diag(1 / sd ** 2))
    return truth, g


def _err(g, truth):
    d = g.poses - truth
    return np.hypot(d[:, 0], d[:, 1]).max(), np.abs(wrap_angle(d[:, 2])).max()


def test_loop_closes_drifted_square():
    sd = np.array([0.02, 0.02, 0.01])
    truth, g = _square(np.random.default_rng(0), sd)
    before, _ = _err(g, truth)
    n = g.n_nodes
    g.add_edge(0, n - 1, relative_pose(truth[0], truth[-1]), np.diag([1e4, 1e4, 1e4]), LOOP)
    g.optimize()
    after, rot = _err(g, truth)
    assert before > 0.5
    assert after < 0.2 and rot < 0.05
    assert np.hypot(*(g.poses[-1, :2] - truth[-1, :2])) < 0.02      # the closure itself holds
    assert len(g.outliers()) == 0


@pytest.mark.parametrize("kernel", ["cauchy"])
def test_robust_kernel_ignores_wrong_loop(kernel):
    sd = np.array([0.02, 0.02, 0.01])
    truth, g = _square(np.random.default_rng(0), sd)
    n = g.n_nodes
    good = g.add_edge(0, n - 1, relative_pose(truth[0], truth[-1]), np.diag([1e4, 1e4, 1e4]), LOOP)
    bad = g.add_edge(10, 50, np.array([3.0, 2.0, 0.5]), np.diag([1e4, 1e4, 1e4]), LOOP)
    g.optimize()
    after, rot = _err(g, truth)
    assert after < 0.2 and rot < 0.05
    assert bad in g.outliers() and good not in g.outliers()


def test_fixed_first_node_and_errors():
    g = PoseGraph(GraphConfig(kernel="none"))
    g.add_node([0.0, 0.0, 0.0])
    g.add_node([1.2, 0.0, 0.0])
    g.add_node([2.1, 0.3, 0.2])
    g.add_edge(0, 1, [1.0, 0.0, 0.0], np.eye(3) * 100)
    g.add_edge(1, 2, [1.0, 0.0, 0.0], np.eye(3) * 100)
    g.optimize()
    np.testing.assert_allclose(g.poses, [[0, 0, 0], [1, 0, 0], [2, 0, 0]], atol=1e-6)
    with pytest.raises(ValueError):
        g.add_edge(0, 5, [0, 0, 0], np.eye(3))


def test_normal_system_equals_the_dense_normal_equations():
    """The compiled assembly into the upper triangle's pattern and its LDLᵀ solve give the dense
    ``H = Σ Jᵀ W J``, ``b = Σ Jᵀ W e`` and the damped step of ``numpy.linalg.solve``."""
    from pslam.agent.slam.pose_graph import NormalSystem

    rng = np.random.default_rng(3)
    truth, g = _square(rng, np.array([0.02, 0.02, 0.01]))
    g.add_edge(0, len(truth) - 1, relative_pose(truth[0], truth[-1]), np.diag([400.0, 400.0, 900.0]), LOOP)
    g.add_edge(5, 40, relative_pose(truth[5], truth[40]) + 0.05, np.diag([100.0, 100.0, 400.0]), LOOP)
    ii, jj, Z, Om, _ = g._arrays()
    x = g.poses + rng.standard_normal(g.poses.shape) * 0.05
    e, A, B = PoseGraph._errors(x, ii, jj, Z, True)
    W = Om * rng.uniform(0.2, 1.0, len(ii))[:, None, None]
    n = g.n_nodes
    col = np.arange(-1, n - 1)                       # node 0 fixed
    nv = 3 * (n - 1)
    H = np.zeros((nv, nv))
    b = np.zeros(nv)
    for k in range(len(ii)):
        for na, Ja in ((ii[k], A[k]), (jj[k], B[k])):
            if col[na] < 0:
                continue
            ra = slice(3 * col[na], 3 * col[na] + 3)
            b[ra] += Ja.T @ W[k] @ e[k]
            for nb, Jb in ((ii[k], A[k]), (jj[k], B[k])):
                if col[nb] >= 0:
                    H[ra, 3 * col[nb]:3 * col[nb] + 3] += Ja.T @ W[k] @ Jb
    system = NormalSystem(ii, jj, col, nv)
    np.testing.assert_allclose(system.assemble(A, B, W, e), b, rtol=1e-12, atol=1e-9)
    upper = np.zeros((nv, nv))
    for cidx in range(nv):                            # the stored upper triangle
        for p in range(system.indptr[cidx], system.indptr[cidx + 1]):
            upper[system.indices[p], cidx] = system.data[p]
    np.testing.assert_allclose(upper, np.triu(H), rtol=1e-12, atol=1e-9)
    for lam in (1e-4, 0.3):                           # the first call orders and factorises, the next refactorises
        want = np.linalg.solve(H + np.diag(lam * np.diag(H) + 1e-12), -b)
        np.testing.assert_allclose(system.solve(lam, b), want, rtol=1e-8, atol=1e-10)


def test_normal_system_falls_back_to_lu_on_a_failed_factorisation(monkeypatch):
    """Where the LDLᵀ factorisation fails (a zero pivot), the step comes from SuperLU instead."""
    import qdldl

    from pslam.agent.slam import pose_graph as pg

    rng = np.random.default_rng(4)
    truth, g = _square(rng, np.array([0.02, 0.02, 0.01]))
    ii, jj, Z, Om, _ = g._arrays()
    e, A, B = PoseGraph._errors(g.poses, ii, jj, Z, True)
    col = np.arange(-1, g.n_nodes - 1)
    system = pg.NormalSystem(ii, jj, col, 3 * (g.n_nodes - 1))
    b = system.assemble(A, B, Om, e)
    want = system.solve(1e-3, b)

    class Failing:
        def __init__(self, *a, **k):
            raise RuntimeError("zero pivot")

    monkeypatch.setattr(qdldl, "Solver", Failing)
    system._solver = None
    np.testing.assert_allclose(system.solve(1e-3, b), want, rtol=1e-8, atol=1e-12)
