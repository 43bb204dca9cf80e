"""``pslam compare``: tiny runs write a table and per-episode results that agree with each other."""
import json


def _main(argv):
    from pslam.cli.main import main
    return main(argv)


def test_compare_explorers_tiny(tmp_path, capsys):
    out = tmp_path / "c"
    assert _main(["compare", "explorers", "--worlds", "l_corridor", "--seeds", "0", "--particles", "2",
                  "--max-steps", "25", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    assert set(res["l_corridor"]) == {"frontier", "prediction-aware"}
    for eps in res["l_corridor"].values():
        assert len(eps) == 1 and 0 < eps[0]["steps"] <= 25
    table = (out / "table.md").read_text()
    assert table.startswith("`pslam compare explorers --worlds l_corridor --seeds 0 ")
    cov = res["l_corridor"]["frontier"][0]["final_coverage"]
    assert f"| l_corridor | final coverage (combined) | {cov:.3f} ± 0.000 |" in table


def test_compare_filters_tiny(tmp_path):
    out = tmp_path / "f"
    assert _main(["compare", "filters", "--worlds", "l_corridor", "--seeds", "0", "--particles", "2",
                  "--max-steps", "20", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    assert [(r["filter"], r["particles"], r["steps"]) for r in res] == [("rbpf", 2, 20), ("pslam", 2, 20)]
    assert all(0 <= r["ate_m"] < 0.5 and 0 < r["map_iou"] <= 1 for r in res)


def test_compare_refuses_an_out_that_is_a_file_before_running(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert _main(["compare", "explorers", "--worlds", "l_corridor", "--out", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pslam: error: --out")


def test_compare_filters_with_the_standard_proposal(tmp_path):
    """``--proposal motion``: the paper's RBPF (odometry motion model only) reaches the filter."""
    out = tmp_path / "m"
    assert _main(["compare", "filters", "--worlds", "l_corridor", "--seeds", "0", "--particles", "3",
                  "--max-steps", "20", "--proposal", "motion", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    assert {r["proposal"] for r in res} == {"motion"} and len(res) == 2
    assert "--proposal motion" in (out / "table.md").read_text()


def test_worlds_take_spaces_or_commas():
    from pslam.cli.compare_cmd import _world_list

    assert _world_list(["office", "random"]) == _world_list(["office,random"]) == ["office", "random"]
    assert _world_list(["office,", "gen:3"]) == ["office", "gen:3"]
