"""``pslam sweep`` and the executors (:mod:`pslam.experiments`): results equal a serial run's,
kill-and-resume runs every cell exactly once, a failing cell is recorded, a malformed spec is
refused before anything runs."""
import json
import sys
import warnings
from collections import Counter

import pytest

from pslam.experiments.engine import ProcessExecutor, RayNotInstalledError, SerialExecutor, make_executor
from pslam.experiments.spec import SpecError, parse_spec
from pslam.experiments.sweep import RESULTS, ResultsFile, run_sweep

#: Wall-clock fields: everything else of a cell's result must be equal wherever it ran.
CLOCK = ("seconds", "timing")


def _spec(out, **over):
    data = {"task": "hitrate", "out": str(out), "axes": {"world": ["l_corridor", "gen:1"], "psi": [0.7, 0.8]},
            "set": {"max_steps": 30}}
    data.update(over)
    return parse_spec(data)


def _strip(result):
    return {k: v for k, v in result.items() if k not in CLOCK}


def _results(out) -> dict:
    return {k: _strip(r["result"]) for k, r in ResultsFile(out / RESULTS).latest().items() if r["status"] == "ok"}


def _cell_counts(out) -> Counter:
    return Counter(r["key"] for r in ResultsFile(out / RESULTS).records() if r["type"] == "cell")


@pytest.mark.parametrize("data, message", [
    ({"axes": {"colour": [1]}}, "axes.colour: unknown axis"),
    ({"axes": {"predictor.no_such_field": [1]}}, "predictor.no_such_field: unknown option"),
    ({"axes": {"world": "gen:5-2"}}, "B < A"),
    ({"axes": {"psi": []}}, "axes.psi: empty axis"),
    ({"task": "explore", "axes": {"seed": "4-1"}}, "empty range"),
    ({"task": "explore", "set": {"env.no_such_option": 1}}, "env.no_such_option: unknown option"),
    ({"task": "explore", "set": {"env.sim.no_such": 1}}, "env.sim.no_such: unknown option"),
    ({"task": "explore", "axes": {"explorer": ["frontier", "magic"]}}, "'magic' is not one of"),
    ({"task": "filters", "set": {"particles": 0}}, "particles: must be >= 1"),
    ({"task": "filters", "set": {"particles": 2.5}}, "particles: expected an integer"),
    ({"task": "nope"}, "task: 'nope' is not one of"),
    ({"axes": {"world": ["office"]}, "colour": 1}, "colour: unknown key"),
])
def test_a_malformed_spec_is_one_clear_error_before_anything_runs(tmp_path, data, message):
    base = {"task": "hitrate", "out": str(tmp_path / "s"), "axes": {"world": ["office"]}}
    with pytest.raises(SpecError, match=message):
        parse_spec({**base, **data})
    spec_file = tmp_path / "bad.yaml"
    spec_file.write_text(json.dumps({**base, **data}))         # JSON is YAML
    from pslam.cli.main import main
    assert main(["sweep", str(spec_file)]) == 2
    assert not (tmp_path / "s").exists()                       # nothing ran, nothing written


def test_kill_and_resume_runs_every_cell_exactly_once(tmp_path, monkeypatch):
    import pslam.eval.hitrate as hitrate

    out = tmp_path / "sweep"
    spec = _spec(out)
    real, calls = hitrate.hitrate_cell, []

    def killed_at_the_third(cell):
        calls.append(cell)
        if len(calls) == 3:
            raise KeyboardInterrupt          # Ctrl-C / a kill in the middle of the sweep
        return real(cell)

    monkeypatch.setattr(hitrate, "hitrate_cell", killed_at_the_third)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(spec, SerialExecutor(), progress=False)
    assert sum(_cell_counts(out).values()) == 2
    with open(out / RESULTS, "a") as f:       # and the kill tore the line being written
        f.write('{"type": "cell", "key": "0123')
    monkeypatch.setattr(hitrate, "hitrate_cell", real)
    with pytest.warns(UserWarning, match="torn last line"):
        s = run_sweep(spec, SerialExecutor(), max_cells=1, progress=False)   # a stop after one more cell
    assert (s.skipped, s.ran, s.left) == (2, 1, 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ResultsFile(out / RESULTS).records()  # repaired: the torn line is gone
    s = run_sweep(spec, SerialExecutor(), progress=False)
    assert (s.skipped, s.ran, s.errors) == (3, 1, 0)
    counts = _cell_counts(out)
    assert sorted(counts) == sorted(c.key for c in spec.cells()) and set(counts.values()) == {1}
    assert run_sweep(spec, SerialExecutor(), progress=False).ran == 0  # done: nothing runs again
    recs = ResultsFile(out / RESULTS).latest()
    one = next(iter(recs.values()))
    assert one["cell"]["max_steps"] == 30 and one["code_version"].startswith("0.") and "seed" in one
    starts = [r for r in ResultsFile(out / RESULTS).records() if r["type"] == "start"]
    assert starts and starts[0]["spec"] == spec.raw
    assert (out / "table.md").read_text().count("| ok |") == 4


def test_a_failing_cell_is_recorded_and_the_rest_complete(tmp_path):
    out = tmp_path / "sweep"
    spec = _spec(out, axes={"world": ["l_corridor", "no_such_world.yaml"]})
    s = run_sweep(spec, SerialExecutor(), progress=False)
    assert (s.ran, s.errors) == (2, 1)
    latest = ResultsFile(out / RESULTS).latest()
    bad = [r for r in latest.values() if r["status"] == "error"]
    assert len(bad) == 1 and bad[0]["cell"]["world"] == "no_such_world.yaml" and "Traceback" in bad[0]["traceback"]
    assert "error:" in (out / "table.md").read_text()
    # --only re-runs one cell alone, from its key
    key = next(k for k, r in latest.items() if r["status"] == "ok")
    assert run_sweep(spec, SerialExecutor(), only=[key[:8]], progress=False).ran == 1
    assert _cell_counts(out)[key] == 2


def test_local_processes_give_the_serial_results(tmp_path):
    from pslam.eval.comparison import compare_filters

    serial_out, pool_out = tmp_path / "serial", tmp_path / "pool"
    spec = _spec(serial_out, axes={"world": ["l_corridor"], "psi": [0.7, 0.8]})
    run_sweep(spec, SerialExecutor(), progress=False)
    serial_filters = compare_filters(["l_corridor"], [0], particles=[2], max_steps=5)
    with ProcessExecutor(workers=2) as executor:
        run_sweep(spec, executor, out=pool_out, progress=False)
        pool_filters = compare_filters(["l_corridor"], [0], particles=[2], max_steps=5, executor=executor)
    assert _results(serial_out) == _results(pool_out) and len(_results(pool_out)) == 2
    assert serial_filters == pool_filters


def test_ray_gives_the_serial_results(tmp_path):
    pytest.importorskip("ray", reason="Ray is the optional 'ray' extra (pip install 'pslam[ray]')")
    serial_out, ray_out = tmp_path / "serial", tmp_path / "ray"
    spec = _spec(serial_out, axes={"world": ["l_corridor"], "psi": [0.7, 0.8]})
    run_sweep(spec, SerialExecutor(), progress=False)
    with make_executor(workers=2, ray="local") as executor:
        run_sweep(spec, executor, out=ray_out, progress=False)
    assert _results(serial_out) == _results(ray_out) and len(_results(ray_out)) == 2


def test_ray_missing_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)              # as if not installed
    with pytest.raises(RayNotInstalledError, match=r"pip install 'pslam\[ray\]'"):
        make_executor(workers=2, ray="auto")
    assert isinstance(make_executor(workers=1), SerialExecutor)  # no --ray: no Ray needed


@pytest.mark.parametrize("text, message", [
    ("task: hitrate\ntask: explore\naxes: {world: [office]}\n", "duplicate key 'task'"),   # not the last one kept
    ("task: [\n", r"not valid YAML: line 2, column 1"),                                    # one line
    ("task: hitrate\nout: [1]\naxes: {world: [office]}\n", "out: expected a folder path"),
    ("task: hitrate\naxes: {world: [office]}\nplot: {y: 5}\n", "plot: expected"),       # not a crash after the run
])
def test_a_malformed_spec_file_is_one_clear_line(tmp_path, capsys, text, message):
    from pslam.experiments.spec import load_spec

    spec_file = tmp_path / "bad.yaml"
    spec_file.write_text(text)
    with pytest.raises(SpecError, match=message):
        load_spec(spec_file)
    from pslam.cli.main import main
    assert main(["sweep", str(spec_file), "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pslam: error:") and "\n" not in err
    assert not (tmp_path / "s").exists()


def test_a_binary_spec_file_is_refused_by_name(tmp_path):
    from pslam.experiments.spec import load_spec

    spec_file = tmp_path / "bin.yaml"
    spec_file.write_bytes(b"\xff\xfe\x00task")
    with pytest.raises(SpecError, match="bin.yaml: binary data"):
        load_spec(spec_file)


def test_a_dead_worker_process_is_one_clear_error_not_a_traceback():
    import os

    from pslam.experiments.engine import WorkerLostError

    with ProcessExecutor(workers=1) as executor:
        with pytest.raises(WorkerLostError, match="a worker process died") as e:
            executor.map(os._exit, [3])                          # the worker is gone mid-cell
    assert isinstance(e.value, OSError)                          # pslam: error: ..., exit status 2
