"""``pslam slam`` end to end (short runs) and the simulator mode."""
import json

import numpy as np
import pytest


def _main(argv):
    from pslam.cli.main import main
    return main(argv)


def test_slam_cli_on_log(tmp_path, carmen_dir):
    out = tmp_path / "o"
    rc = _main(["slam", str(carmen_dir / "intel-noisy.log.gz"), "--particles", "5", "--out", str(out),
                "--ref", str(carmen_dir / "intel-ref.tum"), "--max-scans", "40", "--seed", "2"])
    assert rc == 0
    for f in ("trajectory.tum", "trajectory_online.tum", "odometry.tum", "map.png", "map.yaml",
              "map.pgm", "trajectory.png", "metrics.json"):
        assert (out / f).is_file(), f
    assert not (out / "texture.png").exists()                     # no colour in a CARMEN log
    m = json.loads((out / "metrics.json").read_text())
    assert m["run"]["scans"] == 40 and m["slam"]["pairs"] == 40
    assert m["slam"]["ate_m"] < m["dead_reckoning"]["ate_m"]
    # revisit consistency of the estimate and of the reference (40 scans: no place seen twice yet)
    assert set(m["revisit_consistency"]) == {"slam", "reference"}
    assert m["revisit_consistency"]["slam"]["points"] == 0 and m["summary"]["revisit_mean_mm"] is None
    # the default back end is the pose graph, and the manifest says which ran
    assert json.loads((out / "manifest.json").read_text())["arguments"]["backend"] == "graph"
    from pslam.io.rosmap import read_ros_map
    from pslam.io.tum import read_tum
    rm = read_ros_map(out / "map.yaml")
    assert (rm.state == 1).sum() > 100 and (rm.state == 0).sum() > 1000
    assert len(read_tum(out / "trajectory.tum")) == 40


def test_slam_cli_refuses_the_reference_of_another_log(tmp_path, capsys, carmen_dir):
    rc = _main(["slam", str(carmen_dir / "intel-noisy.log.gz"), "--out", str(tmp_path / "o"), "--max-scans", "20",
                "--ref", str(carmen_dir / "freiburg-079-ref.tum")])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "reference of another log" in err[0]
    assert not (tmp_path / "o").exists()


def test_score_reproduces_the_data_sets_dead_reckoning_row(capsys, carmen_dir):
    """``pslam score LOG REF`` scores the log's odometry: the data sets' README gives intel-noisy
    dead reckoning ATE 9.24 m, RPE 0.047 m / 2.28 deg."""
    assert _main(["score", str(carmen_dir / "intel-noisy.log.gz"), str(carmen_dir / "intel-ref.tum")]) == 0
    m = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert m["kind"] == "log odometry" and m["pairs"] == 902
    assert (round(m["ate_m"], 2), round(m["rpe_trans_m"], 3), round(m["rpe_rot_deg"], 2)) == (9.24, 0.047, 2.28)
    assert _main(["score", str(carmen_dir / "intel-noisy.log.gz"), str(carmen_dir / "freiburg-079-ref.tum")]) == 2
    assert "reference of another log" in capsys.readouterr().err


def test_a_data_set_name_stands_for_its_drifted_log_and_its_reference(tmp_path, capsys, carmen_dir):
    """``pslam slam intel`` runs on intel-noisy.log.gz, scored against intel-ref.tum, and says so;
    ``pslam score EST intel`` takes intel-ref.tum as the reference."""
    out = tmp_path / "o"
    assert _main(["slam", "intel", "--particles", "5", "--out", str(out), "--max-scans", "20"]) == 0
    err = capsys.readouterr().err
    assert "intel-noisy.log.gz" in err and "intel-ref.tum" in err
    m = json.loads((out / "metrics.json").read_text())
    assert m["run"]["scans"] == 20 and m["slam"]["pairs"] == 20
    assert _main(["score", str(out / "trajectory.tum"), "intel"]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["reference"].endswith("intel-ref.tum") and s["ate_m"] == pytest.approx(m["slam"]["ate_m"], abs=1e-4)


def test_slam_cli_bad_input(tmp_path, capsys):
    bad = tmp_path / "bad.log"
    bad.write_text("ODOM 0 0 0 0 0 0 1 h 1\nFLASER 3 1 2\n")
    assert _main(["slam", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pslam: error:") and "no laser messages" in err[0]
    assert _main(["slam", str(bad), "--particles", "0", "--out", str(tmp_path / "o")]) == 2
    assert _main(["slam", "no_such_world_xyz", "--out", str(tmp_path / "o")]) == 2


@pytest.mark.slow
def test_sim_slam_beats_dead_reckoning():
    """Simulated office route (1000 steps = 100 s, a stronger gyro bias and wheel-scale error than
    the defaults so that the drift is clear in a short run). Measured: ATE 0.04 m vs 0.45 m."""
    pytest.importorskip("pslam.sim.slam_env")
    from pslam.agent.slam.rbpf import RBPFConfig
    from pslam.eval.metrics import map_scores, trajectory_scores
    from pslam.eval.runs import run_sim
    sim = {"gyro": {"initial_bias_std": 0.003}, "encoder": {"scale_error_std": 0.01}}
    r = run_sim("office", RBPFConfig(n_particles=10), seed=0, max_steps=1000, sim_config=sim)
    t = np.arange(r.n_scans) * r.extra["control_period"]
    s = trajectory_scores(r.timestamps, r.poses, t, r.truth)
    d = trajectory_scores(t, r.odometry, t, r.truth)
    assert s.ate_m < 0.1 and d.ate_m > 4 * s.ate_m
    g = r.slam.best_map
    m = map_scores(g.occupied(), g.spec, r.world_occupied, r.world_spec, tolerance_cells=1)
    assert m.precision > 0.85
    assert r.slam.texture.has_data


def test_slam_cli_sim_writes_texture(tmp_path):
    pytest.importorskip("pslam.sim.slam_env")
    out = tmp_path / "s"
    assert _main(["slam", "office", "--particles", "3", "--out", str(out), "--max-scans", "150"]) == 0
    import cv2

    tex, occ = cv2.imread(str(out / "texture.png")), cv2.imread(str(out / "map.png"), cv2.IMREAD_GRAYSCALE)
    assert tex is not None and tex.shape[:2] == occ.shape            # same crop as the map
    # the office's walls are coloured: the texture holds saturated (non-grey) pixels where walls were seen
    sat = cv2.cvtColor(tex, cv2.COLOR_BGR2HSV)[..., 1]
    assert (sat > 80).sum() > 200
    m = json.loads((out / "metrics.json").read_text())
    assert {"ate_m", "dead_reckoning_ate_m", "occupied_iou"} <= set(m["summary"])
    assert m["run"]["steps"] == 150 and 0 < m["summary"]["ate_m"] < m["summary"]["dead_reckoning_ate_m"] + 0.05
    assert m["backend"]["nodes"] > 0                  # the default: the graph back end
    from pslam.io.tum import read_tum
    assert len(read_tum(out / "trajectory.tum")) == 150


def test_reproduce_office_writes_its_outputs(tmp_path):
    out = tmp_path / "rep"
    rc = _main(["reproduce", "office", "--particles", "3", "--max-steps", "40", "--video-every", "10",
                "--out", str(out)])
    assert rc == 0
    for f in ("map.png", "trajectory.png", "trajectory_est.tum", "trajectory_true.tum", "map.yaml", "map.pgm",
              "run.mp4", "metrics.md", "metrics.json"):
        assert (out / f).is_file(), f
    m = json.loads((out / "metrics.json").read_text())
    assert m["steps"] == 40 and m["world"] == "office" and m["particles"] == 3
    assert 0.0 <= m["predicted_outside_m2"] <= m["predicted_area_m2"]
    assert "outer walls" in (out / "metrics.md").read_text()
    import cv2

    from pslam.io.rosmap import read_ros_map
    from pslam.io.tum import read_tum
    est, true = read_tum(out / "trajectory_est.tum"), read_tum(out / "trajectory_true.tum")
    assert len(est) == len(true) == 41                 # the start pose and one per step
    assert np.array_equal(est.timestamps, true.timestamps)
    assert np.sqrt(np.mean(np.sum((est.poses[:, :2] - true.poses[:, :2]) ** 2, 1))) == pytest.approx(m["ate_m"],
                                                                                                      abs=1e-3)
    rm = read_ros_map(out / "map.yaml")
    assert (rm.state == 0).sum() > 1000 and (rm.state == 1).sum() > 100   # the first scans mapped the corridor
    video = cv2.VideoCapture(str(out / "run.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 4                   # 40 steps, every 10th frame
    assert m["unreachable_floor_m2"] > 150          # the wing behind the posts (7 rooms + corridor)
    assert "unreachable floor predicted" in (out / "metrics.md").read_text()


def test_reproduce_takes_a_short_range_lidar_and_predictor_overrides(tmp_path):
    out = tmp_path / "lc"
    rc = _main(["reproduce", "l-corridor", "--particles", "2", "--max-steps", "30", "--video-every", "0",
                "--lidar-range", "4", "--predictor", "ends_fallback=true", "--out", str(out)])
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["lidar_range_m"] == 4.0 and m["steps"] == 30
    assert "--max-steps 30 --lidar-range 4 --predictor ends_fallback=true" in (out / "metrics.md").read_text()
    assert _main(["reproduce", "l-corridor", "--lidar-range", "0.05", "--out", str(out)]) == 2


def test_predictor_overrides_parse_and_reject():
    from pslam.cli.common import CommandError, predictor_overrides

    assert predictor_overrides(["chain=true", "max_targets=6", "psi_threshold=0.7", "target_strategy=nearest"]) == {
        "chain": True, "max_targets": 6, "psi_threshold": 0.7, "target_strategy": "nearest"}
    for bad, words in ((["chain=maybe"], "not a valid bool"), (["nope=1"], "KEY one of"), (["chain"], "KEY=VALUE"),
                       (["features=1"], "SECTION.KEY"), (["window_m=-1"], "window_m"), (["max_targets=2.5"], "int"),
                       (["registration.nope=1"], "registration has no key 'nope'; its keys: .*min_overlap"),
                       (["nope.min_overlap=1"], "SECTION one of"),
                       (["verification.min_cells=0"], "min_cells")):
        with pytest.raises(CommandError, match=words):
            predictor_overrides(bad)


def test_predictor_overrides_reach_the_sub_configs():
    from pslam.cli.common import predictor_overrides
    from pslam.eval.hitrate import hitrate_config

    over = predictor_overrides(["registration.min_overlap=40", "features.hough_threshold=12", "chain=true",
                                "registration.min_occupied=9"])
    assert over == {"registration": {"min_overlap": 40, "min_occupied": 9}, "features": {"hough_threshold": 12},
                    "chain": True}
    pc = hitrate_config(predictor=over).predictor
    assert (pc.registration.min_overlap, pc.registration.min_occupied, pc.features.hough_threshold, pc.chain) == \
        (40, 9, 12, True)
    assert pc.verification.min_cells == 20          # untouched sections keep their defaults


def test_slam_cli_matches_a_constant_time_stamp_log_by_order_and_says_so(tmp_path, capsys, carmen_dir):
    out = tmp_path / "b"
    rc = _main(["slam", str(carmen_dir / "belgioioso-noisy.log.gz"), "--particles", "5", "--out", str(out),
                "--ref", str(carmen_dir / "belgioioso-ref.tum"), "--max-scans", "30"])
    assert rc == 0
    assert "matched with the reference by order" in capsys.readouterr().err
    m = json.loads((out / "metrics.json").read_text())
    assert m["slam"]["matching"] == "order" and m["slam"]["pairs"] == 30
    assert m["slam"]["ate_aligned_m"] <= m["slam"]["ate_m"] < m["dead_reckoning"]["ate_m"]
