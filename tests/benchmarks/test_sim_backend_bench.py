"""The argument parsing of benchmarks/sim_backend.py: the runs and the back-end overrides it measures."""
import importlib.util
from pathlib import Path

import pytest

_path = Path(__file__).resolve().parents[2] / "benchmarks" / "sim_backend.py"
_spec = importlib.util.spec_from_file_location("sim_backend", _path)
sb = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sb)


def test_runs_expand_world_and_seed_ranges():
    assert sb.parse_runs("office@0-2,gen:5-6@0") == [("office", 0), ("office", 1), ("office", 2),
                                                     ("gen:5", 0), ("gen:6", 0)]
    with pytest.raises(SystemExit, match="WORLD@SEEDS"):
        sb.parse_runs("office")


def test_overrides_are_typed_and_applied_on_top_of_the_simulator_config():
    sets = sb.parse_sets(["refit_rounds=0", "refinement.n_eff=2", "corridor_direct=false"])
    assert sets == {"refit_rounds": 0, "refinement": {"n_eff": 2.0}, "corridor_direct": False}
    cfg = sb.backend_config(sets)
    from pslam.eval.runs import sim_backend_config
    base = sim_backend_config()
    assert cfg.refit_rounds == 0 and cfg.refinement.n_eff == 2.0 and not cfg.corridor_direct
    assert cfg.seq_sd_theta == base.seq_sd_theta and cfg.refinement.point_sd == base.refinement.point_sd
    with pytest.raises(SystemExit, match="not a valid int"):
        sb.parse_sets(["refit_rounds=two"])
    with pytest.raises(SystemExit, match="KEY=VALUE"):
        sb.parse_sets(["no_such_field=1"])


def test_filter_overrides_reach_the_rbpf_config():
    cfg = sb.filter_config(["proposal_noise_scale=0.15", "motion.min_sd_xy=0.002"])
    assert cfg.proposal_noise_scale == 0.15 and cfg.motion.min_sd_xy == 0.002
    assert sb.filter_config([]) == type(cfg)()
    with pytest.raises(SystemExit, match="--rbpf 'nope=1'"):
        sb.filter_config(["nope=1"])
