"""CARMEN log reader and TUM trajectory I/O."""
import gzip
import math
import warnings

import numpy as np
import pytest

from pslam.io.carmen import CarmenFormatError, CarmenLogWarning, read_carmen
from pslam.io.tum import TumFormatError, read_tum, write_tum


def _flaser(n, r, pose, ts):
    x, y, th = pose
    return (f"FLASER {n} " + " ".join(f"{v:.2f}" for v in r) +
            f" {x} {y} {th} {x} {y} {th} {ts} host {ts}")


EXCERPT = [
    "# CARMEN log excerpt",
    "PARAM robot_front_laser_max 50.0 nohost 0",
    "ODOM 0.000000 0.000000 0.000000 0 0 0 0.000246 pippo 0.000246",
    _flaser(5, [1, 2, 3, 4, 50], (0.1, 0.0, 0.0), 1.5),
    "ODOM 0.2 0.0 0.05 0.1 0.0 0 1.7 pippo 1.7",
    "FLASER 5 1.0 2.0 3.0",                                      # truncated
    "SYNC some other message 3.0",                               # skipped, not malformed
    _flaser(5, [1, 1, 1, 1, 1], (0.3, 0.1, 0.1), 2.5),
    "ODOM 0.4 x 0.1 0 0 0 2.6 pippo 2.6",                        # non-numeric
    "ROBOTLASER1 0 -1.5707963 3.1415926 0.7853981 40.0 0.01 0 5 1 2 3 4 5 0 "
    "0.5 0.2 0.2 0.45 0.2 0.2 0 0 0 0 0 3.0 host 3.0",
    "RAWLASER1 0 -1.5707963 3.1415926 0.7853981 40.0 0.01 0 5 2 2 2 2 2 0 3.4 host 3.4",
    "ODOM 0.6 0.4 0.3 0 0 0 3.8 pippo 3.8",
]


def _write(tmp_path, lines, gz=False):
    p = tmp_path / ("log.gz" if gz else "log.txt")
    text = "\n".join(lines) + "\n"
    if gz:
        with gzip.open(p, "wt") as f:
            f.write(text)
    else:
        p.write_text(text)
    return p


@pytest.mark.parametrize("gz", [False, True])
def test_excerpt_with_malformed_lines(tmp_path, gz):
    p = _write(tmp_path, EXCERPT, gz)
    with pytest.warns(CarmenLogWarning) as rec:
        log = read_carmen(p)
    assert len(rec) == 1                                         # one warning with the count
    msg = str(rec[0].message)
    assert "2 malformed line(s)" in msg and "6" in msg and "9" in msg
    assert [n for n, _ in log.malformed] == [6, 9]
    assert [s.kind for s in log.scans] == ["FLASER", "FLASER", "ROBOTLASER1", "RAWLASER1"]
    assert len(log.odometry) == 3
    s0 = log.scans[0]
    assert s0.timestamp == 1.5 and s0.max_range == 50.0          # PARAM robot_front_laser_max
    assert s0.ranges.dtype == np.float32 and list(s0.ranges) == [1, 2, 3, 4, 50]
    assert s0.angles[0] == pytest.approx(-math.pi / 2)
    assert s0.angle_increment == pytest.approx(math.pi / 5)
    assert s0.pose == pytest.approx([0.1, 0.0, 0.0])
    rl = log.scans[2]
    assert rl.max_range == 40.0 and rl.angle_increment == pytest.approx(math.pi / 4)
    assert rl.pose == pytest.approx([0.5, 0.2, 0.2]) and rl.odom_pose == pytest.approx([0.45, 0.2, 0.2])
    # RAWLASER has no pose: interpolated from ODOM at t = 3.4 between 1.7 and 3.8
    raw = log.scans[3]
    f = (3.4 - 1.7) / (3.8 - 1.7)
    assert raw.pose == pytest.approx([0.2 + f * 0.4, 0.4 * f, 0.05 + f * 0.25])
    assert log.scan_odometry().shape == (4, 3)


def test_clean_log_no_warning_and_max_scans(tmp_path):
    lines = [line for i, line in enumerate(EXCERPT, 1) if i not in (6, 9)]
    p = _write(tmp_path, lines)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = read_carmen(p, max_scans=1)
    assert len(log.scans) == 1 and not log.malformed


def _range_log(declared, scans):
    lines = [f"PARAM robot_front_laser_max {declared} nohost 0"]
    for i, r in enumerate(scans):
        lines += [f"ODOM {0.1 * i} 0 0 0 0 0 {i}.0 h {i}.0", _flaser(len(r), r, (0.1 * i, 0.0, 0.0), i + 0.5)]
    return lines


def test_declared_max_range_contradicted_by_the_readings_gives_way_to_the_no_return_code(tmp_path):
    # declared 10 m, but real returns at 12-30 m and a no-return code at 51.15 / 51.16 m (edmonton)
    p = _write(tmp_path, _range_log(10, [[2, 12, 25, 51.15, 51.16], [3, 30, 4, 5, 51.15]]))
    with pytest.warns(CarmenLogWarning, match=r"declares a front-laser max range of 10 m.*using max range 51.15 m"):
        log = read_carmen(p)
    assert [s.max_range for s in log.scans] == pytest.approx([51.15, 51.15])
    assert read_carmen(p, max_range=10.0).scans[0].max_range == 10.0     # an explicit value wins
    # declared 80.99 m with readings above it only at the SICK's no-return code: kept, no warning
    p = _write(tmp_path, _range_log(80.99, [[2, 12, 25, 81.91, 81.91], [3, 30, 4, 5, 81.91]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_carmen(p).scans[0].max_range == pytest.approx(80.99)


def test_unusable_files(tmp_path):
    with pytest.raises(CarmenFormatError, match="no such file"):
        read_carmen(tmp_path / "missing.log")
    p = _write(tmp_path, ["ODOM 0 0 0 0 0 0 1 h 1"])
    with pytest.raises(CarmenFormatError, match="no laser messages"):
        read_carmen(p)


def test_tum_round_trip(tmp_path):
    ts = np.array([0.5, 1.0, 2.25])
    poses = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 3.0], [-0.5, 0.25, -3.1]])
    p = write_tum(tmp_path / "t.tum", ts, poses)
    t = read_tum(p)
    assert np.allclose(t.timestamps, ts)
    assert np.allclose(t.poses[:, :2], poses[:, :2])
    assert np.allclose(np.cos(t.poses[:, 2] - poses[:, 2]), 1.0)
    (tmp_path / "bad.tum").write_text("# c\n1 2 3\n")
    with pytest.raises(TumFormatError, match=r"bad.tum:2"):
        read_tum(tmp_path / "bad.tum")




def test_real_logs_parse(carmen_dir):
    with pytest.warns(CarmenLogWarning, match=r"4 scan\(s\) out of time order"):   # sorted by time
        log = read_carmen(carmen_dir / "intel-noisy.log.gz")
    assert len(log.scans) == 910 and len(log.scans[0].ranges) == 180 and not log.malformed
    ref = read_tum(carmen_dir / "intel-ref.tum")
    assert np.array_equal(log.scan_timestamps(), np.sort(ref.timestamps, kind="stable"))
