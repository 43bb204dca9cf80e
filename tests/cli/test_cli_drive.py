"""``pslam drive`` and ``pslam worlds``: short drives write a summary that matches the run."""
import json

import cv2


def _main(argv):
    from pslam.cli.main import main
    return main(argv)


def test_drive_route_writes_summary_and_frame(tmp_path, capsys):
    out = tmp_path / "d"
    assert _main(["drive", "l_corridor", "--steps", "30", "--video-every", "0", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 30 and s["driver"] == "route" and s["world"] == "l_corridor"
    assert 0.2 < s["path_length_m"] < 30 * 0.1 * 1.2 and s["collision_steps"] == 0   # ≤ 1.2 m/s for 3 s
    assert cv2.imread(str(out / "drive.png")) is not None and not (out / "drive.mp4").exists()


def test_drive_refuses_an_unknown_route(tmp_path, capsys):
    assert _main(["drive", "l_corridor", "--route", "nowhere", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no route 'nowhere'" in err[0] and "A_to_C" in err[0]


def test_worlds_lists_the_builtin_worlds(capsys):
    assert _main(["worlds"]) == 0
    names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert names == ["l_corridor", "office"]


def test_drive_refuses_a_negative_video_every(tmp_path, capsys):
    assert _main(["drive", "l_corridor", "--video-every", "-1", "--out", str(tmp_path / "d")]) == 2
    assert "--video-every must be >= 0" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()
