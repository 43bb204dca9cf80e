"""``pslam train`` / ``pslam evaluate`` on the command line: clear errors, a written table."""
import json

import pytest

pytest.importorskip("sb3_contrib")


def _main(argv):
    from pslam.cli.main import main
    return main(argv)


def test_evaluate_explorers_only_writes_table(tmp_path, capsys):
    out = tmp_path / "ev"
    assert _main(["evaluate", "none", "--worlds", "l_corridor", "--explorers", "frontier", "--particles", "2",
                  "--max-steps", "30", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    assert res["l_corridor"]["frontier"][0]["steps"] == 30 and res["_meta"]["explorers"] == ["frontier"]
    assert "| l_corridor (1 × 1 seeds) | final coverage (combined) |" in (out / "table.md").read_text()


def test_train_and_evaluate_refuse_bad_input(tmp_path, capsys):
    assert _main(["evaluate", str(tmp_path / "missing.zip"), "--out", str(tmp_path / "e")]) == 2
    assert "no such policy file" in capsys.readouterr().err
    assert _main(["evaluate", "none", "--explorers", "nope", "--worlds", "l_corridor",
                  "--out", str(tmp_path / "e")]) == 2
    assert "unknown explorer" in capsys.readouterr().err
    assert _main(["train", "--out", str(tmp_path / "t"), "--resume"]) == 2
    assert "no run to resume" in capsys.readouterr().err
    assert _main(["train", "--out", str(tmp_path / "t"), "--timesteps", "0"]) == 2
    assert "total_timesteps must be >= 1" in capsys.readouterr().err


def test_train_predictor_seed_ranges_are_one_clear_error(capsys):
    from pslam.cli.main import main

    for seeds in ("5-3", "5-x", ","):
        assert main(["train-predictor", "--seeds", seeds]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("pslam: error: --seeds") and "\n" not in err
    assert main(["train-predictor", "--occ-weight", "0"]) == 2
    assert "--occ-weight > 0" in capsys.readouterr().err
