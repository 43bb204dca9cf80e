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
