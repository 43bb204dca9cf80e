"""Hit-rate metrics on hand-made rasters, pruning, and a short end-to-end run through the CLI."""
import json

import numpy as np
import pytest

from pslam.agent.prediction.hypothesis import HypothesisLayer
from pslam.agent.prediction.registration import RigidTransform
from pslam.core.geometry import GridSpec
from pslam.eval.hitrate import HitRecorder, score
from pslam.eval.tables import pooled, table_row

SPEC = GridSpec(0.1, 0.0, 0.0, 10, 10)


def test_score_strict_and_tolerance():
    final = np.zeros((10, 10), np.int8)
    final[5, :] = 1                                     # observed wall on row 5
    first = np.full((10, 10), -1, np.int8)
    first[4, 0:4] = 1                                   # predicted wall one row low: wrong strictly
    first[5, 4:8] = 1                                   # predicted wall in place: right
    first[7, 0:6] = 0                                   # predicted floor: right
    first[5, 8:10] = 0                                  # predicted floor on the wall: wrong
    layer = HypothesisLayer((10, 10))
    m = score(first, final, np.full((10, 10), -1, np.int8), np.ones((10, 10), bool), SPEC, layer,
              gt_occ=final == 1)
    s, t = m["hit"]["strict"], m["hit"]["tolerance1"]
    assert s["occupied"] == {"cells": 8, "correct": 4, "precision": 0.5}
    assert s["free"]["cells"] == 8 and s["free"]["correct"] == 6
    assert s["accuracy"] == pytest.approx(10 / 16)
    assert t["occupied"]["precision"] == 1.0                       # one row off is within tolerance
    # (5, 8) is next to the predicted wall at (5, 7): tolerated; (5, 9) is not
    assert t["free"]["correct"] == 7
    g = m["ground_truth"]["strict"]
    assert g["occupied"]["tp"] == 4 and g["occupied"]["fp"] == 4 and g["occupied"]["fn"] == 6
    assert m["area"]["predicted_m2"] == pytest.approx(16 * 0.01)
    # chance: every cell was attempted; the final map is 10 wall cells of 100
    assert m["hit"]["chance"] == {"cells": 100, "occupied_cells": 10, "occupied": 0.1, "free": 0.9}
    row = table_row("x", m)
    assert row.startswith("| x |") and " 50.0 (8)" in row and " 10.0 /  90.0 " in row
    p = pooled([m, m])
    assert p["hit"]["strict"]["occupied"]["cells"] == 16
    assert p["hit"]["strict"]["occupied"]["precision"] == 0.5
    assert p["hit"]["chance"]["cells"] == 200 and p["hit"]["chance"]["occupied"] == 0.1


def test_chance_counts_only_attempted_cells_the_final_map_knows():
    from pslam.eval.hitrate import chance
    final = np.full((4, 4), -1, np.int8)
    final[0, :] = 1
    final[1, :] = 0
    attempted = np.zeros((4, 4), bool)
    attempted[0, :2] = attempted[1, :] = attempted[3, :] = True     # row 3 never observed
    assert chance(attempted, final) == {"cells": 6, "occupied_cells": 2, "occupied": 2 / 6, "free": 4 / 6}


def test_recorder_keeps_prediction_at_first_observation():
    rec = HitRecorder((4, 4))
    tri = np.full((4, 4), -1, np.int8)
    state = np.full((4, 4), -1, np.int8)
    state[0, 0] = 1
    rec.observe(tri, state)
    tri[0, 0] = 0                       # observed (free) while predicted occupied
    rec.observe(tri, state)
    state[0, 0] = 0                     # a later change of the layer does not rewrite history
    rec.observe(tri, state)
    assert rec.first_pred[0, 0] == 1


def test_prune_drops_predictions_behind_an_observed_wall():
    tri = np.full((20, 30), -1, np.int8)
    tri[:, :10] = 0
    tri[:, 10] = 1                                    # the wall is now fully observed
    layer = HypothesisLayer(tri.shape)
    rr, cc = np.mgrid[0:20, 11:30]
    st = np.where(cc == 20, 1, 0).astype(np.int8)
    layer.add(np.full(tri.shape, -1, np.int8), rr.ravel(), cc.ravel(), st.ravel(), 0.9,
              RigidTransform(0, 0, 0), (0, 11, 20, 19), (0, 0))
    assert layer.prune_disconnected(tri) == 20 * 19
    assert (layer.state == -1).all()
    # with an opening in the wall the predicted room (up to and including its predicted far wall,
    # column 20) stays; the cells behind that predicted wall are cut off and go
    tri[5:9, 10] = 0
    layer2 = HypothesisLayer(tri.shape)
    layer2.add(np.full(tri.shape, -1, np.int8), rr.ravel(), cc.ravel(), st.ravel(), 0.9,
               RigidTransform(0, 0, 0), (0, 11, 20, 19), (0, 0))
    assert layer2.prune_disconnected(tri) == 20 * 9
    assert (layer2.state[:, 11:20] == 0).all() and (layer2.state[:, 20] == 1).all()
    assert (layer2.state[:, 21:] == -1).all()


def test_cli_predict_short_office_run(tmp_path):
    from pslam.cli.main import main

    rc = main(["predict", "office", "--max-steps", "700", "--out", str(tmp_path), "--scale", "1"])
    assert rc == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert {"hit", "ground_truth", "hypotheses", "area", "timing", "config"} <= set(m)
    assert m["config"]["prediction_resolution"] == pytest.approx(0.1)
    assert (tmp_path / "predict.png").stat().st_size > 1000
    assert "| office |" in (tmp_path / "hitrate.md").read_text()


def test_cli_bad_input(capsys):
    from pslam.cli.main import main

    assert main(["predict", "no_such_world", "--out", "/tmp/x"]) == 2
    assert "error" in capsys.readouterr().err
    assert main(["eval", "hitrate", "--worlds", "gen:3-1"]) == 2
    assert main(["predict", "office", "--every", "0", "--max-steps", "5"]) == 2


def test_cli_compare_puts_predictors_side_by_side(tmp_path, capsys):
    from pslam.cli.main import main

    out = tmp_path / "cmp"
    argv = ["eval", "hitrate", "--worlds", "office", "--max-steps", "400", "--out", str(out),
            "--compare", "default", "psi_threshold=0.6,gap_walls_m=2"]
    assert main(argv) == 0
    table = (out / "table.md").read_text()
    rows = [r for r in table.splitlines() if r.startswith("| office")]
    assert [r.split("|")[1].strip() for r in rows] == ["office [default]", "office [psi_threshold=0.6,gap_walls_m=2]"]
    m = json.loads((out / "metrics.json").read_text())
    assert set(m) == {"default", "psi_threshold=0.6,gap_walls_m=2"} and set(m["default"]) == {"office"}
    assert m["default"]["office"]["config"]["predictor"]["psi_threshold"] == pytest.approx(0.8)
    assert m["psi_threshold=0.6,gap_walls_m=2"]["office"]["config"]["predictor"]["gap_walls_m"] == 2
    # one run alone gives the same numbers as its row
    assert main(["eval", "hitrate", "--worlds", "office", "--max-steps", "400", "--out", str(tmp_path / "one")]) == 0
    one = json.loads((tmp_path / "one" / "metrics.json").read_text())["office"]
    assert one["hit"] == m["default"]["office"]["hit"]
    capsys.readouterr()
    for bad in (["method=nope"], ["gap_walls_m"], ["default", "default"], [","]):
        assert main(["eval", "hitrate", "--worlds", "office", "--compare", *bad]) == 2
        assert "--compare" in capsys.readouterr().err


def test_predict_on_a_log_where_registration_finds_nothing_names_the_real_building_recipe(carmen_dir, tmp_path,
                                                                                         capsys):
    from pslam.cli.main import main

    assert main(["predict", "edmonton", "--max-scans", "60", "--out", str(tmp_path / "p"), "--scale", "1"]) == 0
    out = capsys.readouterr().out
    assert "note: registration predicted under 1 %" in out and "gap_walls_m=2" in out
    assert "learned_free_precision=0.95" in out
    pytest.importorskip("torch")
    argv = ["predict", "edmonton", "--max-scans", "60", "--out", str(tmp_path / "c"), "--scale", "1",
            "--predictor", "method=learned", "learned_free_precision=0.95"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "calibration: the network's floor" in out                # what the robot found of its floor
    cal = json.loads((tmp_path / "c" / "metrics.json").read_text())["calibration"]["free"]
    assert cal["target"] == pytest.approx(0.95) and cal["observed_cells"] >= 0
    assert main(["predict", "office", "--max-steps", "300", "--out", str(tmp_path / "o"), "--scale", "1"]) == 0
    assert "note:" not in capsys.readouterr().out                 # a simulated world: no note


def test_walls_aligned_to_observed_lines_are_more_often_right_on_a_generated_office():
    """Generator seed 105 (tuning split 100-139 of session 20): registration's copied walls one
    cell beside the building's wall lines made its predicted-occupied precision 68 %."""
    from pslam.eval.hitrate import evaluate_run, hitrate_config
    from pslam.eval.sources import load_source

    run = load_source("gen:105")
    on = evaluate_run(run, hitrate_config()).metrics["hit"]["strict"]
    off = evaluate_run(run, hitrate_config(predictor={"align_walls": False, "registration": {"snap_deg": 0.0}}))
    off = off.metrics["hit"]["strict"]
    assert on["occupied"]["precision"] >= off["occupied"]["precision"] + 0.15
    assert on["occupied"]["precision"] >= 0.87
    assert on["free"]["cells"] >= 0.95 * off["free"]["cells"]        # the floor stays


def test_hidden_side_walls_are_kept_only_where_the_observed_wall_reaches_them(monkeypatch):
    """Generator seed 111 (tuning split 100-139): the walls predicted behind an observed wall,
    one cell past its line, are right only where the wall's far face reaches that cell; the fine
    map says where (session 21). Measured 98.2 % with it against 87.5 % without."""
    import pslam.eval.hitrate as hitrate
    from pslam.eval.sources import load_source

    run = load_source("gen:111")
    on = hitrate.evaluate_run(run, hitrate.hitrate_config()).metrics
    monkeypatch.setattr(hitrate, "FineMap", lambda *a: None)         # the predictor without the fine map
    off = hitrate.evaluate_run(run, hitrate.hitrate_config()).metrics
    occ_on, occ_off = on["hit"]["strict"]["occupied"], off["hit"]["strict"]["occupied"]
    assert occ_on["precision"] >= 0.95 and occ_on["precision"] >= occ_off["precision"] + 0.05
    gt_on, gt_off = (m["ground_truth"]["strict"]["occupied"]["recall"] for m in (on, off))
    assert gt_on >= gt_off - 0.005                                    # what it drops was wrong
