"""Hostile logs and trajectories: CARMEN logs out of time order, with invalid ranges, binary or
corrupt; TUM files with bad quaternions or binary content; odometry jumps in a log; strict JSON out
of ``pslam score``. Each either is one clear error naming the file (or line), or one counted
warning with the rest processed — never a traceback."""
import gzip
import json
import math
import warnings

import numpy as np
import pytest

from pslam.io.carmen import CarmenFormatError, CarmenLogWarning, read_carmen
from pslam.io.json_out import json_safe, to_json
from pslam.io.tum import TumFormatError, TumWarning, read_tum, write_tum
from synthetic import SegmentWorld, loop_route

N_BEAMS = 181
ANGLES = -math.pi / 2 + math.pi / N_BEAMS * np.arange(N_BEAMS)     # FLASER's convention: step pi / n


def _flaser(ranges, pose, ts) -> str:
    x, y, th = pose
    return (f"FLASER {len(ranges)} " + " ".join(f"{v:.3f}" for v in ranges) +
            f" {x:.6f} {y:.6f} {th:.6f} {x:.6f} {y:.6f} {th:.6f} {ts:.6f} host {ts:.6f}")


def _synthetic_log(path, n=60, times=None, poses=None, ranges=None):
    """A FLASER log of ``n`` scans along the synthetic loop (exact ranges unless given)."""
    world = SegmentWorld.box_rooms()
    true = loop_route(400)[:n]
    poses = true if poses is None else poses
    times = np.arange(n) * 0.5 if times is None else times
    lines = []
    for k in range(n):
        r = world.raycast(true[k], ANGLES, 50.0) if ranges is None else ranges[k]
        lines.append(_flaser(r, poses[k], times[k]))
    path.write_text("\n".join(lines) + "\n")
    return path


def _main(argv):
    from pslam.cli.main import main
    return main(argv)


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pslam: error: "), err     # one line, no traceback
    return err[0]


# ------------------------------------------------------------------------------------- CARMEN

def test_carmen_out_of_order_scans_are_sorted_with_one_counted_warning(tmp_path):
    t = np.arange(10, dtype=float)
    t[[3, 4]] = t[[4, 3]]                 # one inverted pair
    t[7:] = [1.5, 1.6, 1.7]               # three scans stamped before earlier ones
    p = _synthetic_log(tmp_path / "shuffled.log", n=10, times=t)
    with pytest.warns(CarmenLogWarning) as rec:
        log = read_carmen(p)
    assert len(rec) == 1 and "4 scan(s) out of time order" in str(rec[0].message)
    assert "shuffled.log" in str(rec[0].message)
    assert log.n_out_of_order == 4
    ts = log.scan_timestamps()
    assert np.all(np.diff(ts) >= 0) and len(ts) == 10          # nothing dropped, time runs forward
    assert [s.line for s in log.scans][:3] == [1, 2, 8]        # stable: the late scans moved, in their order


@pytest.mark.parametrize("clock", ["constant", "backwards_then_constant"])
def test_carmen_unusable_clock_keeps_file_order_silently(tmp_path, clock):
    t = np.full(10, 1.0e9)
    if clock == "backwards_then_constant":                    # infinite-corridor's clock
        t[:4] = [-0.446, -0.913, -1.343, -1.82]
        t[4:] = 4294970000.0
    p = _synthetic_log(tmp_path / "c.log", n=10, times=t)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = read_carmen(p)
    assert [s.line for s in log.scans] == list(range(1, 11)) and log.n_out_of_order == 0


def test_carmen_negative_ranges_and_all_zero_scans_are_counted_and_invalid(tmp_path):
    world = SegmentWorld.box_rooms()
    true = loop_route(400)[:8]
    ranges = [world.raycast(q, ANGLES, 50.0) for q in true]
    ranges[2] = ranges[2].copy()
    ranges[2][:5] = -1.0                  # five negative readings
    ranges[5] = np.zeros(N_BEAMS)         # an all-zero scan
    p = _synthetic_log(tmp_path / "r.log", n=8, ranges=ranges)
    with pytest.warns(CarmenLogWarning) as rec:
        log = read_carmen(p)
    msgs = [str(w.message) for w in rec]
    assert len(msgs) == 2
    assert "5 negative range reading(s)" in msgs[0] and "1 scan(s) without any positive range" in msgs[1]
    assert "line 6" in msgs[1]
    assert log.n_negative_ranges == 5 and log.n_empty_scans == 1 and len(log.scans) == 8
    assert np.all(log.scans[2].ranges[:5] == 0)                # invalid = 0, like a dropout
    assert np.all(log.scans[5].ranges == 0)


def test_carmen_without_usable_scan_is_one_error(tmp_path, capsys):
    p = _synthetic_log(tmp_path / "zero.log", n=3, ranges=[np.zeros(N_BEAMS)] * 3)
    with pytest.raises(CarmenFormatError, match=r"zero.log: no usable scan: none of the 3 scans"):
        read_carmen(p)
    bad = tmp_path / "trunc.log"
    bad.write_text("FLASER 5 1 2 3\nFLASER 3 1 x 3 0 0 0 0 0 0 1 h 1\n")
    with pytest.raises(CarmenFormatError, match=r"trunc.log: no usable scan: no laser messages .* all 2 are malformed"):
        read_carmen(bad)
    assert _main(["slam", str(p), "--out", str(tmp_path / "o"), "--particles", "2"]) == 2
    assert "no usable scan" in _one_error_line(capsys)


def test_carmen_binary_and_corrupt_gzip_are_one_error_naming_the_file(tmp_path, capsys):
    binary = tmp_path / "image.log"
    binary.write_bytes(bytes(range(256)) * 40)
    with pytest.raises(CarmenFormatError, match=r"image.log: binary data"):
        read_carmen(binary)
    good = _synthetic_log(tmp_path / "g.log", n=20)
    raw = gzip.compress(good.read_bytes())
    corrupt = tmp_path / "corrupt.log.gz"
    corrupt.write_bytes(raw[:30] + bytes(200) + raw[230:])     # deflate data destroyed near the start
    with pytest.raises(CarmenFormatError, match=r"corrupt.log.gz: "):
        read_carmen(corrupt)
    for f in (binary, corrupt):
        assert _main(["slam", str(f), "--out", str(tmp_path / "o"), "--particles", "2"]) == 2
        assert f.name in _one_error_line(capsys)


def test_a_gzip_cut_short_keeps_its_scans_with_one_warning_naming_the_line(tmp_path):
    """A log whose download stopped early: the scans before the cut are used, one warning says where."""
    from pslam.io.carmen import CarmenLogWarning
    good = _synthetic_log(tmp_path / "g.log", n=400)
    raw = gzip.compress(good.read_bytes())
    cut = tmp_path / "cut.log.gz"
    cut.write_bytes(raw[:len(raw) // 2])
    with pytest.warns(CarmenLogWarning, match=r"cut.log.gz: the file is cut short after line \d+ .*the \d+ scans "
                                              r"before it are used") as rec:
        log = read_carmen(cut)
    assert 0 < len(log.scans) < 400 and not log.malformed
    assert len([w for w in rec if issubclass(w.category, CarmenLogWarning)]) == 1


# ------------------------------------------------------------------------------------- TUM

def _tum(tmp_path, quat, name="q.tum"):
    p = tmp_path / name
    p.write_text("0.0 0 0 0 0 0 0 1\n" f"1.0 1 0 0 {quat}\n" "2.0 2 0 0 0 0 0 1\n")
    return p


def test_tum_zero_quaternion_is_an_error_naming_the_line(tmp_path):
    with pytest.raises(TumFormatError, match=r"q.tum:2: zero quaternion"):
        read_tum(_tum(tmp_path, "0 0 0 0"))


def test_tum_far_from_unit_quaternion_is_an_error_naming_the_line(tmp_path):
    with pytest.raises(TumFormatError, match=r"q.tum:2: quaternion .* norm 2"):
        read_tum(_tum(tmp_path, "0 0 0 2"))


def test_tum_nearly_unit_quaternion_is_normalised_with_one_warning(tmp_path):
    s = math.sin(0.25) * 1.0005, math.cos(0.25) * 1.0005     # yaw 0.5 rad, norm 1.0005
    with pytest.warns(TumWarning, match=r"1 quaternion\(s\) .* normalised \(first: line 2\)"):
        traj = read_tum(_tum(tmp_path, f"0 0 {s[0]:.9f} {s[1]:.9f}"))
    assert traj.poses[1, 2] == pytest.approx(0.5, abs=1e-6)
    p = write_tum(tmp_path / "w.tum", [0, 1], [[0, 0, 0.3], [1, 1, -2.0]])   # 9 printed digits: silent
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_tum(p)


def test_tum_binary_file_is_one_error_naming_the_file(tmp_path, capsys):
    p = tmp_path / "bin.tum"
    p.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))
    with pytest.raises(TumFormatError, match=r"bin.tum: binary data"):
        read_tum(p)
    est = write_tum(tmp_path / "e.tum", [0, 1], [[0, 0, 0], [1, 0, 0]])
    assert _main(["score", str(est), str(p)]) == 2
    assert "bin.tum" in _one_error_line(capsys)


# ------------------------------------------------------------------------------------- JSON

def test_json_out_has_no_nan_and_refuses_what_slips_through():
    text = to_json({"a": float("nan"), "b": [np.float32("inf"), 1.5], "c": np.int64(3), "d": (np.bool_(True),)})
    assert json.loads(text) == {"a": None, "b": [None, 1.5], "c": 3, "d": [True]}
    assert "NaN" not in text and "Infinity" not in text
    assert json_safe(1.23456789, digits=3) == 1.235
    with pytest.raises(ValueError, match="not JSON compliant"):   # allow_nan=False: what slips through fails
        to_json({"x": object()}, default=lambda o: float("nan"))


def test_score_with_undefined_rpe_prints_null_with_the_reason(tmp_path, capsys):
    t = np.arange(5) * 0.1
    poses = np.column_stack([t * 0.5, np.zeros(5), np.zeros(5)])        # 0.2 m of path: no 1 m RPE pair
    est = write_tum(tmp_path / "est.tum", t, poses + [0.01, 0, 0])
    ref = write_tum(tmp_path / "ref.tum", t, poses)
    assert _main(["score", str(est), str(ref)]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)                                     # strict JSON parses
    assert "NaN" not in captured.out
    assert out["rpe_trans_m"] is None and out["rpe_rot_deg"] is None and out["rpe_pairs"] == 0
    assert "span less than --delta 1 m" in out["rpe_null_reason"]
    assert out["ate_m"] == pytest.approx(0.01)
    assert "note: no RPE pair" in captured.err


# ------------------------------------------------------------------------------------- odometry jumps

@pytest.mark.parametrize("jump", [1e6, 1e300])
def test_odometry_jump_in_a_log_is_a_counted_kidnapping_not_a_crash(tmp_path, capsys, jump):
    n = 40
    true = loop_route(400)[:n]
    odom = true.copy()
    odom[20, 0] += jump                       # one glitched odometry pose, the rest of the log is fine
    p = _synthetic_log(tmp_path / "jump.log", n=n, poses=odom)
    out = tmp_path / "o"
    rc = _main(["slam", str(p), "--out", str(out), "--particles", "3", "--seed", "1"])
    err = capsys.readouterr().err
    assert rc == 0, err
    warned = [line for line in err.splitlines() if "treated as a kidnapping" in line]
    assert len(warned) == 1 and "pslam: warning: RBPF step 20" in warned[0]   # one line, no source echo
    traj = read_tum(out / "trajectory.tum")
    assert len(traj) == n and np.all(np.isfinite(traj.poses))
    assert np.all(np.abs(traj.poses[:, :2]) < 100)             # the particles never went to the glitch
    err = np.hypot(*(traj.poses[:, :2] - true[:, :2]).T)
    assert err.max() < 0.5


def test_rbpf_counts_kidnaps_and_refuses_a_non_finite_start():
    from pslam.agent.slam.rbpf import RBPF, RBPFConfig

    world = SegmentWorld.box_rooms()
    true = loop_route(400)[:12]
    f = RBPF(RBPFConfig(n_particles=3, max_odometry_jump_m=2.0), seed=0)
    with pytest.raises(ValueError, match="first scan is not finite"):
        f.process([math.nan, 0, 0], np.ones(N_BEAMS), ANGLES, 50.0)
    odom = true.copy()
    odom[4, 0] += 3.0                        # 3 m > 2 m: a jump, and back again on the next scan
    odom[8] = [math.inf, 0, 0]
    with pytest.warns(RuntimeWarning) as rec:
        for k in range(len(true)):
            f.process(odom[k], world.raycast(true[k], ANGLES, 50.0), ANGLES, 50.0, timestamp=k)
    assert len(rec) == 1                     # warned once ...
    assert f.n_kidnaps == 4                  # ... counted every time: to and from each glitch
    assert np.all(np.isfinite(f.best_pose()))
    assert len(f.online_trajectory()[0]) == len(true)
