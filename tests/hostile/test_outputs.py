"""The ``--out`` rule (:mod:`pslam.cli.common`, :mod:`pslam.io.run_folder`): refused before any
work, no stale files of an earlier run, no half-written files or manifest after an interrupt."""
import json
import os

import pytest

from pslam.io.run_folder import MANIFEST, STAGING_PREFIX, OutputFolderError, RunFolder, read_manifest


def _main(argv):
    from pslam.cli.main import main
    return main(argv)


def _listing(folder):
    """Every entry under ``folder`` (relative paths), hidden ones included."""
    return sorted(os.path.relpath(os.path.join(r, n), folder) for r, ds, fs in os.walk(folder) for n in ds + fs)


def _files(folder):
    """Every file under ``folder`` (relative paths), hidden ones included."""
    return sorted(os.path.relpath(os.path.join(r, n), folder) for r, _, fs in os.walk(folder) for n in fs)


def _assert_complete(folder):
    """The folder holds exactly the files its manifest lists (with their sizes), and no debris."""
    m = read_manifest(folder)
    assert m is not None and m["complete"] is True
    listed = {f["path"]: f["bytes"] for f in m["files"]}
    assert sorted([*listed, MANIFEST]) == _files(folder)
    for name, size in listed.items():
        assert (folder / name).stat().st_size == size
    return m


# the smallest run of each command, and where to make it fail before any work
SMALL = {
    "slam": (["slam", "office", "--particles", "2", "--max-scans", "20"], "pslam.eval.runs.run_sim"),
    "drive": (["drive", "l_corridor", "--steps", "5", "--video-every", "0"], "pslam.sim.slam_env.PSlamEnv"),
    "predict": (["predict", "l_corridor", "--max-steps", "30"], "pslam.cli.predict_cmd.load_source"),
    "reproduce": (["reproduce", "l-corridor", "--particles", "2", "--max-steps", "5", "--video-every", "0"],
                  "pslam.eval.reproduce.reproduce"),
    "eval hitrate": (["eval", "hitrate", "--worlds", "l_corridor", "--max-steps", "30"],
                     "pslam.cli.predict_cmd.load_source"),
    "compare": (["compare", "filters", "--worlds", "l_corridor", "--seeds", "0", "--particles", "2",
                 "--max-steps", "5"], "pslam.eval.comparison.compare_filters"),
}


def _no_work(monkeypatch, target):
    def fail(*a, **k):
        raise AssertionError(f"{target} ran although --out was refused")
    monkeypatch.setattr(target, fail)


# --------------------------------------------------------------------------- checked before any work

@pytest.mark.parametrize("command", sorted(SMALL))
def test_an_out_that_is_a_file_is_refused_before_any_work(command, tmp_path, capsys, monkeypatch):
    argv, work = SMALL[command]
    _no_work(monkeypatch, work)
    f = tmp_path / "file"
    f.write_text("mine")
    assert _main(argv + ["--out", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0] == f"pslam: error: --out {f}: is a file, not a folder; choose a folder"
    assert f.read_text() == "mine"


@pytest.mark.parametrize("command", sorted(SMALL))
def test_a_folder_with_foreign_files_is_refused_even_with_overwrite(command, tmp_path, capsys, monkeypatch):
    argv, work = SMALL[command]
    _no_work(monkeypatch, work)
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    for extra in ([], ["--overwrite"]):
        assert _main(argv + ["--out", str(out)] + extra) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "notes.txt" in err[0] and "--overwrite" in err[0]
    assert _listing(out) == ["notes.txt"]


def test_an_out_below_a_file_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    _no_work(monkeypatch, "pslam.eval.runs.run_sim")
    (tmp_path / "file").write_text("x")
    assert _main(SMALL["slam"][0] + ["--out", str(tmp_path / "file" / "o")]) == 2
    assert "cannot create the folder" in capsys.readouterr().err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_folder_that_cannot_be_written_is_refused(tmp_path, capsys, monkeypatch):
    _no_work(monkeypatch, "pslam.eval.runs.run_sim")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert _main(SMALL["slam"][0] + ["--out", str(ro)]) == 2
    finally:
        ro.chmod(0o700)
    assert "cannot write into the folder" in capsys.readouterr().err


# --------------------------------------------------------------------------- a second run into one folder

def test_a_second_run_needs_overwrite_and_leaves_no_stale_files(tmp_path, capsys):
    """A simulated run writes texture.png and metrics.json; a log run without --ref writes
    neither: with --overwrite, the first run's files are gone (issue 14: "scans": 300 beside
    a 100-scan run)."""
    out = tmp_path / "s"
    assert _main(SMALL["slam"][0] + ["--out", str(out)]) == 0
    first = _assert_complete(out)
    assert {"texture.png", "metrics.json"} <= {f["path"] for f in first["files"]}
    assert first["command"] == "slam" and first["arguments"]["max_scans"] == 20
    capsys.readouterr()

    drive = SMALL["drive"][0] + ["--out", str(out)]
    assert _main(drive) == 2                                  # a previous run, no --overwrite
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "previous 'pslam slam' run" in err[0] and "--overwrite" in err[0]
    assert read_manifest(out) == first                        # refused: nothing touched

    assert _main(drive + ["--overwrite"]) == 0
    second = _assert_complete(out)
    assert second["command"] == "drive"
    assert sorted(f["path"] for f in second["files"]) == ["drive.png", "summary.json"]
    assert not (out / "texture.png").exists() and not (out / "metrics.json").exists()


def test_a_log_run_without_ref_removes_the_metrics_of_a_run_with_ref(tmp_path, carmen_dir):
    log, ref = str(carmen_dir / "intel-noisy.log.gz"), str(carmen_dir / "intel-ref.tum")
    out = tmp_path / "s"
    base = ["slam", log, "--particles", "2", "--out", str(out)]
    assert _main(base + ["--ref", ref, "--max-scans", "30"]) == 0
    assert json.loads((out / "metrics.json").read_text())["run"]["scans"] == 30
    assert _main(base + ["--max-scans", "20", "--overwrite"]) == 0
    m = _assert_complete(out)
    assert not (out / "metrics.json").exists() and "metrics.json" not in {f["path"] for f in m["files"]}


# --------------------------------------------------------------------------- interrupted runs

def _interrupt(monkeypatch, target, exc=KeyboardInterrupt, call=2):
    """Make the writer ``target`` (``module.name``) raise ``exc`` on its ``call``-th call."""
    import importlib

    module, name = target.rsplit(".", 1)
    real = getattr(importlib.import_module(module), name)
    calls = []

    def writer(*a, **k):
        calls.append(a)
        if len(calls) == call:
            raise exc("interrupted while writing")
        return real(*a, **k)
    monkeypatch.setattr(target, writer)
    return calls


# each writer is interrupted after the command has written at least one file
@pytest.mark.parametrize("command, writer, call", [("slam", "pslam.io.tum.write_tum", 2),
                                                   ("drive", "pslam.io.atomic.write_text_atomic", 1),
                                                   ("predict", "pslam.io.atomic.write_text_atomic", 2),
                                                   ("reproduce", "pslam.io.tum.write_tum", 2)])
def test_an_interrupt_while_writing_leaves_no_manifest_and_no_partial_file(command, writer, call, tmp_path, capsys,
                                                                          monkeypatch):
    argv = SMALL[command][0]
    calls = _interrupt(monkeypatch, writer, call=call)
    out = tmp_path / "new" / "o"
    assert _main(argv + ["--out", str(out)]) == 130
    assert len(calls) == call and "interrupted" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()                    # the folders this run created are gone


def test_an_interrupted_overwrite_leaves_the_previous_run_intact(tmp_path, capsys, monkeypatch):
    out = tmp_path / "s"
    assert _main(SMALL["drive"][0] + ["--out", str(out)]) == 0
    before = {p: (out / p).read_bytes() for p in _listing(out)}
    _interrupt(monkeypatch, "pslam.io.tum.write_tum")
    assert _main(SMALL["slam"][0] + ["--out", str(out), "--overwrite"]) == 130
    assert {p: (out / p).read_bytes() for p in _listing(out)} == before
    assert read_manifest(out)["command"] == "drive"


def test_an_error_mid_run_leaves_nothing(tmp_path, capsys, monkeypatch):
    _interrupt(monkeypatch, "pslam.io.tum.write_tum", exc=OSError)
    out = tmp_path / "o"
    assert _main(SMALL["slam"][0] + ["--out", str(out)]) == 2
    assert "interrupted while writing" in capsys.readouterr().err and not out.exists()


# --------------------------------------------------------------------------- train keeps its run folder

@pytest.mark.slow                                     # ~7 s: importing torch and sb3
def test_train_checks_its_folder_up_front_and_keeps_a_finished_runs_manifest(tmp_path, capsys):
    pytest.importorskip("sb3_contrib")
    f = tmp_path / "file"
    f.write_text("x")
    assert _main(["train", "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("x")
    assert _main(["train", "--out", str(foreign), "--resume"]) == 2
    assert "holds no config.json" in capsys.readouterr().err and _listing(foreign) == ["notes.txt"]
    run = tmp_path / "run"                                     # a finished run of another config
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"seed": 99}))
    (run / MANIFEST).write_text(json.dumps({"complete": True, "command": "train", "files": []}))
    assert _main(["train", "--out", str(run)]) == 2
    assert "another config" in capsys.readouterr().err
    assert read_manifest(run) is not None                      # a refused run does not unmark it


# --------------------------------------------------------------------------- RunFolder itself

def test_run_folder_commit_replaces_listed_files_and_prunes(tmp_path):
    out = tmp_path / "o"
    with RunFolder(out, "demo", {"n": 1}) as run:
        (run.staging / "sub").mkdir()
        (run.staging / "sub" / "a.txt").write_text("a")
        (run.staging / "b.txt").write_text("bb")
        assert _listing(out) == [run.staging.name, f"{run.staging.name}/b.txt", f"{run.staging.name}/sub",
                                 f"{run.staging.name}/sub/a.txt"]
    assert run.files == [out / "b.txt", out / "sub" / "a.txt", out / MANIFEST]
    m = _assert_complete(out)
    assert m["arguments"] == {"n": 1} and [f["bytes"] for f in m["files"]] == [2, 1]
    with pytest.raises(OutputFolderError, match="--overwrite"):
        RunFolder(out, "demo").prepare()
    with RunFolder(out, "demo", overwrite=True) as run:
        (run.staging / "c.txt").write_text("c")
    assert _listing(out) == ["c.txt", MANIFEST]               # sub/ went with its only file


def test_run_folder_removes_a_killed_runs_staging_folder(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    dead = out / f"{STAGING_PREFIX}999999999-0000"
    dead.mkdir()
    (dead / "half.tum").write_text("1 2")
    with RunFolder(out, "demo") as run:
        (run.staging / "a.txt").write_text("a")
    assert _listing(out) == ["a.txt", MANIFEST]


def test_overwrite_never_deletes_outside_the_folder(tmp_path):
    """An edited manifest listing ``../`` paths or a path through a symlinked folder deletes nothing there."""
    outside = tmp_path / "keep"
    outside.mkdir()
    (outside / "precious.txt").write_text("x")
    out = tmp_path / "o"
    with RunFolder(out, "demo") as run:
        (run.staging / "a.txt").write_text("a")
    (out / "link").symlink_to(outside, target_is_directory=True)
    m = json.loads((out / MANIFEST).read_text())
    m["files"] += [{"path": "../keep/precious.txt", "bytes": 1}, {"path": "link/precious.txt", "bytes": 1}]
    (out / MANIFEST).write_text(json.dumps(m))
    with RunFolder(out, "demo", overwrite=True) as run:
        (run.staging / "b.txt").write_text("b")
    assert (outside / "precious.txt").read_text() == "x"
    assert not (out / "a.txt").exists() and (out / "b.txt").is_file()
