"""``run_sim(backend="graph")``: a seeded short office drive through the loop-closing back end
returns the back end's corrected trajectory (a pose per scan, nodes only at the filter's updates)."""
import numpy as np
import pytest


@pytest.fixture(scope="module")
def graph_run():
    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.eval.runs import run_sim
    return run_sim("office", RBPFConfig(n_particles=5), seed=0, max_steps=700, backend="graph", texture=False)


def test_sim_graph_run_returns_the_corrected_trajectory(graph_run):
    from pslam.eval.slam_report import sim_run_metrics
    r = graph_run
    b = r.extra["backend"]
    assert r.poses.shape == (r.n_scans, 3) and r.online_poses.shape == (r.n_scans, 3)
    assert len(r.timestamps) == r.n_scans
    # nodes are the filter's updates (gated every 0.1 m / 0.05 rad), not every 10 Hz scan
    assert 0 < b["nodes"] < r.n_scans
    assert b["closures"] > 0 and b["loop_edges"] > 0
    # the output is the back end's graph, not the filter's own path
    backend = r.slam.backend
    assert np.allclose(r.poses, backend.trajectory()[1])
    _, filt = r.slam.trajectory()
    assert not np.allclose(r.poses, filt)
    m = sim_run_metrics(r, 0)["summary"]
    assert m["ate_m"] < 0.1 and m["rpe_trans_m"] < 0.02
    assert r.slam.best_map.occupied().any()


def test_sim_graph_run_is_deterministic_with_or_without_the_worker_process(graph_run):
    """The back end's work runs in a worker process by default (``BackendConfig.background``); run
    in the caller's process instead, the same seed gives the same episode, bit for bit (scans that
    are not keyframes included)."""
    from dataclasses import replace

    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.eval.runs import run_sim, sim_backend_config
    assert sim_backend_config().background
    again = run_sim("office", RBPFConfig(n_particles=5), seed=0, max_steps=700, backend="graph", texture=False,
                    backend_config=replace(sim_backend_config(), background=False))
    assert np.array_equal(again.poses, graph_run.poses)
    assert np.array_equal(again.online_poses, graph_run.online_poses)
    same = {k: again.extra["backend"][k] for k in ("timing_s", "worker")}
    assert again.extra["backend"] == graph_run.extra["backend"] | same


def test_sim_backend_rejects_unknown_name():
    from pslam.eval.runs import run_sim
    with pytest.raises(ValueError):
        run_sim("office", backend="nope")


def test_a_lagged_back_end_makes_the_same_nodes_later(graph_run):
    """``BackendConfig.lag_nodes``: the same keyframes become nodes, each from the filter's lineage
    some keyframes later, so the result differs; it still has a pose per scan, and the worker
    process gives the same result as the caller's."""
    from dataclasses import replace

    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.eval.runs import run_sim, sim_backend_config
    runs = [run_sim("office", RBPFConfig(n_particles=5), seed=0, max_steps=700, backend="graph", texture=False,
                    backend_config=replace(sim_backend_config(), lag_nodes=15, background=bg)) for bg in (True, False)]
    lagged, inline = runs
    assert lagged.poses.shape == graph_run.poses.shape == lagged.online_poses.shape
    assert lagged.extra["backend"]["nodes"] == graph_run.extra["backend"]["nodes"]
    assert not np.array_equal(lagged.poses, graph_run.poses)
    assert np.array_equal(inline.poses, lagged.poses) and np.array_equal(inline.online_poses, lagged.online_poses)
