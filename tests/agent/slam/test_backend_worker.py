"""The back end's worker process (:mod:`pslam.agent.slam.backend_worker`): the caller takes over
its state, and a failure in it surfaces as one error naming the back end, with the child's
traceback."""
import numpy as np
import pytest

from pslam.agent.slam.backend_worker import BackendWorker, can_fork
from pslam.agent.slam.graph_backend import GraphBackend

pytestmark = pytest.mark.skipif(not can_fork(), reason="this process cannot fork a back-end worker")


def test_the_caller_takes_over_the_workers_state():
    gb = GraphBackend()
    gb._worker = BackendWorker(gb)
    gb._worker.submit("_add_node", (np.zeros(3), np.zeros(3), np.full(8, 2.0), np.linspace(-1, 1, 8), 30.0, 0.5))
    gb._worker.submit("_add_node", (None, np.array([0.5, 0.0, 0.1]), np.full(8, 2.0), np.linspace(-1, 1, 8),
                                    30.0, 1.0))
    assert gb.graph.n_nodes == 0                   # the work happened in the child
    gb._n_keys = 2
    gb.close()
    assert gb._worker is None and gb._n_keys == 2  # the caller's own fields are kept
    assert gb.graph.n_nodes == 2 and gb.timestamps == [0.5, 1.0]
    assert np.allclose(gb.online_poses()[-1], [0.5, 0.0, 0.1])


def test_a_failure_in_the_worker_is_one_clear_error():
    gb = GraphBackend()
    gb._worker = BackendWorker(gb)
    gb._worker.submit("_add_offset", (np.zeros(3),))          # a missing argument: TypeError in the child
    with pytest.raises(RuntimeError, match="back end failed in its worker process(.|\n)*TypeError"):
        gb.trajectory()
    gb._worker = None


def test_a_dead_worker_is_reported():
    gb = GraphBackend()
    w = gb._worker = BackendWorker(gb)
    w._proc.kill()
    w._proc.join()
    with pytest.raises(RuntimeError, match="exited unexpectedly"):
        gb.stats()
    gb._worker = None


def test_optimize_from_outside_ends_the_worker():
    """``optimize()`` changes the back end, so it cannot run on a copy while the worker goes on
    with another: the back end takes the worker's state over and works in line from there."""
    gb = GraphBackend()
    gb._worker = BackendWorker(gb)
    gb._worker.submit("_add_node", (np.zeros(3), np.zeros(3), np.full(8, 2.0), np.linspace(-1, 1, 8), 30.0, 0.0))
    gb.optimize()
    assert gb._worker is None and gb.graph.n_nodes == 1
