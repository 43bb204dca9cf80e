"""Reader for CARMEN laser logs (plain text or gzip), as used by the Radish data sets.

Messages understood (the rest, e.g. PARAM-less SYNC, TRUEPOS, NEFF, RLASER, are skipped):

``ODOM x y theta tv rv accel ipc_timestamp host logger_timestamp``
    robot odometry pose.
``FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ipc_timestamp host logger_timestamp``
    front laser (old format). ``x y theta`` is the *laser* pose, ``odom_*`` the robot pose, both in
    the odometry frame. The beams span 180 deg counter-clockwise from -90 deg; the angular step is
    ``pi / n`` (the convention of GMapping's CARMEN reader; for n = 180 / 360 that is the SICK's
    1 / 0.5 deg) unless ``flaser_angle_increment`` says otherwise.
``ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r_1..r_n
m rem_1..rem_m laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv fwd_safety side_safety
turn_axis ipc_timestamp host logger_timestamp``
    new-style laser with its own geometry and pose.
``RAWLASER1..4 type start_angle fov resolution max_range accuracy remission_mode n r_1..r_n m
rem_1..rem_m ipc_timestamp host logger_timestamp``
    laser without a pose: the pose is interpolated from the ODOM messages around it (in time),
    scans outside the ODOM time span take the nearest ODOM pose.
``PARAM name value ...``
    kept in :attr:`CarmenLog.params` (``robot_front_laser_max`` sets FLASER's max range, unless
    the readings contradict it: see :func:`_check_declared_max`).

Timestamps are the *logger* timestamp (the last field), which is what the reference TUM files of
``shared/datasets`` use. Lines that cannot be parsed (truncated, non-numeric, wrong field count) are
counted and reported once through :func:`warnings.warn` with their line numbers; every other line is
still used. Two more stream problems are each one counted :class:`CarmenLogWarning`, and handled:

* **Invalid ranges**: a negative reading becomes 0 (invalid, as a dropout: range consumers ignore
  readings below their minimum range); a scan with no positive reading at all (an all-zero scan)
  is kept for its pose, with no measurement.
* **Scans out of time order** (stamped earlier than a scan before them; the intel log has 4): when
  the log's clock is usable (more than half of the consecutive scans have increasing stamps) the
  scans are sorted stably by timestamp, so that a trajectory written from them never runs
  backwards. A log without a usable clock keeps file order, silently: ``belgioioso`` carries one
  constant time stamp on every message, ``infinite-corridor``'s runs backwards (-0.45, -0.91,
  -1.34, -1.82 s) and then stays constant; sorting would reverse its start.
  :func:`pslam.eval.metrics.match_poses` matches such logs to a reference by order.

A file that is not a CARMEN log at all (binary data, a corrupt gzip stream) or holds no usable
scan raises :class:`CarmenFormatError` naming the file.
"""
from __future__ import annotations

import gzip
import math
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Max range assumed for FLASER when the log has no ``robot_front_laser_max`` PARAM (m). SICK
#: LMS readings at 81.83 / 81.91 m are "no return" values and are >= this.
DEFAULT_FLASER_MAX_RANGE = 80.0

LASER_MESSAGES = ("FLASER", "ROBOTLASER1", "ROBOTLASER2", "RAWLASER1", "RAWLASER2", "RAWLASER3",
                  "RAWLASER4")


class CarmenFormatError(ValueError):
    """The file cannot be read as a CARMEN log at all (missing, unreadable, no laser messages)."""


class CarmenLogWarning(UserWarning):
    """Some lines of a CARMEN log were malformed and skipped."""


@dataclass
class LaserScan:
    """One laser scan.

    ``pose`` is the laser's pose in the odometry frame (``x, y, theta``), ``odom_pose`` the robot's
    odometry pose at the same time. ``ranges`` are metres; values ``>= max_range`` mean no return,
    0 an invalid reading (a negative value in the file).
    Beam ``i`` points at ``angle_min + i * angle_increment`` (radians, CCW from the laser heading).
    """

    timestamp: float
    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    max_range: float
    pose: np.ndarray
    odom_pose: np.ndarray
    kind: str = "FLASER"
    line: int = 0
    remissions: np.ndarray | None = None

    @property
    def angles(self) -> np.ndarray:
        """Beam angles (radians, float64)."""
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))


@dataclass
class OdomReading:
    """One ODOM message: ``pose`` = ``(x, y, theta)`` in the odometry frame, velocities ``tv, rv``."""

    timestamp: float
    pose: np.ndarray
    tv: float = 0.0
    rv: float = 0.0
    line: int = 0


@dataclass
class CarmenLog:
    """A parsed log: laser ``scans`` and ``odometry`` in file order, ``params``, and the
    ``malformed`` lines as ``(line_number, reason)``."""

    path: Path
    scans: list[LaserScan] = field(default_factory=list)
    odometry: list[OdomReading] = field(default_factory=list)
    params: dict[str, str] = field(default_factory=dict)
    malformed: list[tuple[int, str]] = field(default_factory=list)
    #: negative readings set to 0 (invalid), scans with no positive reading, scans found out of time order
    n_negative_ranges: int = 0
    n_empty_scans: int = 0
    n_out_of_order: int = 0

    def scan_timestamps(self) -> np.ndarray:
        return np.array([s.timestamp for s in self.scans], np.float64)

    def scan_odometry(self) -> np.ndarray:
        """``(N, 3)`` odometry poses of the laser at each scan (dead reckoning of the laser)."""
        return np.array([s.pose for s in self.scans], np.float64).reshape(-1, 3)


class _Bad(Exception):
    pass


def _floats(tokens, what):
    try:
        v = [float(t) for t in tokens]
    except ValueError:
        raise _Bad(f"non-numeric {what}") from None
    if not all(math.isfinite(x) for x in v):
        raise _Bad(f"non-finite {what}")
    return v


def _count(tokens, i, what):
    if i >= len(tokens):
        raise _Bad(f"truncated before {what}")
    try:
        n = int(tokens[i])
    except ValueError:
        raise _Bad(f"{what} is not an integer: {tokens[i]!r}") from None
    if n < 0 or n > 100000:
        raise _Bad(f"implausible {what} {n}")
    return n


def _need(tokens, n, what):
    if len(tokens) < n:
        raise _Bad(f"truncated {what}: {len(tokens)} fields, expected {n}")


def _parse_flaser(t, max_range, increment):
    n = _count(t, 1, "number of readings")
    _need(t, 2 + n + 6 + 3, "FLASER")
    ranges = np.array(_floats(t[2:2 + n], "range"), np.float32)
    pose = _floats(t[2 + n:2 + n + 6], "pose")
    ts = _floats([t[2 + n + 6], t[-1]], "timestamp")
    if len(t) != 2 + n + 9:
        raise _Bad(f"FLASER has {len(t)} fields, expected {2 + n + 9}")
    inc = increment if increment is not None else (math.pi / n if n else 0.0)
    return LaserScan(ts[1], ranges, -math.pi / 2, inc, max_range,
                     np.array(pose[:3]), np.array(pose[3:6]), "FLASER")


def _parse_new_laser(t, kind):
    _need(t, 9, kind)
    ltype, start, fov, res, maxr, acc, rmode = _floats(t[1:8], "laser configuration")
    n = _count(t, 8, "number of readings")
    ranges = np.array(_floats(t[9:9 + n], "range"), np.float32) if n else np.zeros(0, np.float32)
    _need(t, 9 + n + 1, kind)
    m = _count(t, 9 + n, "number of remissions")
    j = 10 + n + m
    rem = np.array(_floats(t[10 + n:j], "remission"), np.float32) if m else None
    if kind.startswith("ROBOTLASER"):
        _need(t, j + 11 + 3, kind)
        v = _floats(t[j:j + 6], "pose")
        tail = 11
        lp, rp = np.array(v[:3]), np.array(v[3:6])
    else:
        lp = rp = None
        tail = 0
    if len(t) != j + tail + 3:
        raise _Bad(f"{kind} has {len(t)} fields, expected {j + tail + 3}")
    ts = _floats([t[-3], t[-1]], "timestamp")
    return LaserScan(ts[1], ranges, start, res, maxr, lp, rp, kind, remissions=rem)


#: Exceptions of a damaged gzip stream (bad header or CRC, truncated, corrupt deflate data).
GZIP_ERRORS = (OSError, EOFError, zlib.error)


def _open_text(path: Path):
    """The log as text lines; :class:`CarmenFormatError` if its start is binary (NUL bytes, which
    no text log holds) or a gzip stream that cannot be decompressed."""
    with open(path, "rb") as f:
        magic = f.read(2)
    opener = gzip.open if magic == b"\x1f\x8b" else open
    try:
        with opener(path, "rb") as f:
            head = f.read(65536)
    except GZIP_ERRORS as e:
        raise CarmenFormatError(f"{path}: not a readable gzip file: {e}") from None
    nul = head.find(b"\0")
    if nul >= 0:
        raise CarmenFormatError(f"{path}: binary data (a NUL byte at offset {nul}): not a CARMEN text log")
    return opener(path, "rt", errors="replace")


def read_carmen(path: str | Path, *, flaser_angle_increment: float | None = None,
                max_range: float | None = None, max_scans: int | None = None) -> CarmenLog:
    """Parse a CARMEN log (gzip detected from the file's magic bytes).

    ``max_range`` overrides every laser's max range; ``max_scans`` stops after that many scans.
    Raises :class:`CarmenFormatError` if the file is missing, unreadable or holds no laser scan.
    """
    path = Path(path)
    if not path.is_file():
        raise CarmenFormatError(f"{path}: no such file")
    log = CarmenLog(path)
    flaser_max = None
    lineno, cut = 0, None
    try:
        fh = _open_text(path)
        with fh:
            for lineno, line in enumerate(fh, 1):
                t = line.split()
                if not t or t[0].startswith("#"):
                    continue
                kind = t[0]
                try:
                    if kind == "ODOM":
                        if len(t) != 10:
                            raise _Bad(f"ODOM has {len(t)} fields, expected 10")
                        v = _floats(t[1:6], "pose/velocity")
                        ts = _floats([t[-1]], "timestamp")[0]
                        log.odometry.append(OdomReading(ts, np.array(v[:3]), v[3], v[4], lineno))
                    elif kind == "FLASER":
                        if flaser_max is None:
                            try:
                                flaser_max = float(log.params.get("robot_front_laser_max",
                                                                  DEFAULT_FLASER_MAX_RANGE))
                            except ValueError:
                                flaser_max = DEFAULT_FLASER_MAX_RANGE
                        s = _parse_flaser(t, flaser_max, flaser_angle_increment)
                        s.line = lineno
                        log.scans.append(s)
                    elif kind in LASER_MESSAGES:
                        s = _parse_new_laser(t, kind)
                        s.line = lineno
                        log.scans.append(s)
                    elif kind == "PARAM":
                        if len(t) >= 3:
                            log.params[t[1]] = t[2]
                    else:
                        continue
                except _Bad as e:
                    log.malformed.append((lineno, f"{kind}: {e}"))
                    continue
                if max_scans is not None and len(log.scans) >= max_scans:
                    break
    except GZIP_ERRORS as e:
        if not log.scans:
            raise CarmenFormatError(f"{path}: cannot read: {e}") from None
        cut = f"{path}: the file is cut short after line {lineno} ({e}); the {len(log.scans)} scans before it are used"
    if not log.scans:
        bad = [m for m in log.malformed if m[1].split(":")[0] in LASER_MESSAGES]
        why = "no laser messages (FLASER/ROBOTLASER1/RAWLASER) " + (
            f"that parse: all {len(bad)} are malformed (first: line {bad[0][0]}: {bad[0][1]})" if bad else "found")
        raise CarmenFormatError(f"{path}: no usable scan: {why}")
    if max_range is not None:
        for s in log.scans:
            s.max_range = float(max_range)
    _fill_missing_poses(log)
    _check_ranges(log)
    if max_range is None:
        _check_declared_max(log)
    _sort_by_time(log)
    if cut is not None:
        warnings.warn(cut, CarmenLogWarning, stacklevel=2)
    if log.malformed:
        nums = [str(n) for n, _ in log.malformed]
        shown = ", ".join(nums[:20]) + (", ..." if len(nums) > 20 else "")
        warnings.warn(f"{path}: skipped {len(log.malformed)} malformed line(s): {shown} "
                      f"(first: line {log.malformed[0][0]}: {log.malformed[0][1]})",
                      CarmenLogWarning, stacklevel=2)
    return log


def _check_ranges(log: CarmenLog) -> None:
    """Negative readings → 0 (invalid); count them and the scans left without a positive reading
    (one warning each); :class:`CarmenFormatError` when no scan has one."""
    empty_lines = []
    for s in log.scans:
        neg = s.ranges < 0
        if neg.any():
            log.n_negative_ranges += int(neg.sum())
            s.ranges[neg] = 0.0
        if not (s.ranges > 0).any():
            empty_lines.append(s.line)
    log.n_empty_scans = len(empty_lines)
    if log.n_empty_scans == len(log.scans):
        raise CarmenFormatError(f"{log.path}: no usable scan: none of the {len(log.scans)} scans has a positive range")
    if log.n_negative_ranges:
        warnings.warn(f"{log.path}: {log.n_negative_ranges} negative range reading(s) treated as invalid (0)",
                      CarmenLogWarning, stacklevel=3)
    if empty_lines:
        warnings.warn(f"{log.path}: {len(empty_lines)} scan(s) without any positive range (first: line "
                      f"{empty_lines[0]}) kept for their pose, with no measurement", CarmenLogWarning, stacklevel=3)


#: Readings within this distance (m) of a log's largest FLASER reading are the laser's "no return"
#: code (edmonton's 51.15 / 51.16 m, the SICK's 81.83 / 81.91 m).
NO_RETURN_CLUSTER_M = 0.05
#: Share of the positive FLASER readings that may lie between the declared max range and the
#: no-return code before the declared value is taken to be a setting, not the laser's limit.
MAX_RANGE_CONTRADICTED = 0.01


def _check_declared_max(log: CarmenLog) -> None:
    """``robot_front_laser_max`` is CARMEN's *setting* for the front laser, which modules such as
    its mapper use to drop long readings; it need not be the laser's limit. ``edmonton`` declares
    10 m while 35 % of its readings are real returns between 10 m and its no-return code 51.15 m:
    taken as declared, every one of them would be a "no return" and large halls would lose their
    walls. When more than :data:`MAX_RANGE_CONTRADICTED` of the positive FLASER readings lie
    between the declared max and the cluster of largest readings, the FLASER max range becomes the
    bottom of that cluster (one :class:`CarmenLogWarning` says so); ``read_carmen(max_range=)``
    still overrides everything."""
    fl = [s for s in log.scans if s.kind == "FLASER"]
    if not fl:
        return
    declared = fl[0].max_range
    r = np.concatenate([s.ranges for s in fl])
    r = r[r > 0]
    if not len(r) or r.max() <= declared:
        return
    code = float(r[r >= r.max() - NO_RETURN_CLUSTER_M].min())
    between = int(np.count_nonzero((r >= declared) & (r < code)))
    if between <= MAX_RANGE_CONTRADICTED * len(r):
        return
    for s in fl:
        s.max_range = code
    warnings.warn(f"{log.path}: the log declares a front-laser max range of {declared:g} m, but "
                  f"{between} of its {len(r)} readings ({100 * between / len(r):.1f} %) lie between that "
                  f"and its largest readings ({code:.2f} m, taken as the no-return code): using "
                  f"max range {code:.2f} m (read_carmen(max_range=...) overrides)", CarmenLogWarning, stacklevel=3)


def _sort_by_time(log: CarmenLog) -> None:
    """Sort the scans stably by timestamp when some are out of order (one counted warning), if the
    clock is usable (more than half of the consecutive stamps increase); else keep file order, silently."""
    t = log.scan_timestamps()
    late = t < np.maximum.accumulate(t)          # stamped earlier than a scan before it
    if not late.any() or np.count_nonzero(np.diff(t) > 0) <= (len(t) - 1) / 2:
        return
    log.n_out_of_order = int(late.sum())
    k = int(np.argmax(late))
    first, before = log.scans[k], float(t[:k].max())
    log.scans = [log.scans[i] for i in np.argsort(t, kind="stable")]
    warnings.warn(f"{log.path}: {log.n_out_of_order} scan(s) out of time order (first: line {first.line}, "
                  f"t = {first.timestamp:.6f} after t = {before:.6f}); scans sorted by timestamp",
                  CarmenLogWarning, stacklevel=3)


def _fill_missing_poses(log: CarmenLog) -> None:
    """Give RAWLASER scans (no pose of their own) the ODOM pose interpolated at their time."""
    missing = [s for s in log.scans if s.pose is None]
    if not missing:
        return
    if not log.odometry:
        raise CarmenFormatError(f"{log.path}: RAWLASER scans but no ODOM to give them a pose")
    ot = np.array([o.timestamp for o in log.odometry])
    op = np.array([o.pose for o in log.odometry])
    order = np.argsort(ot, kind="stable")
    ot, op = ot[order], op[order]
    c = np.unwrap(op[:, 2])
    for s in missing:
        x = np.interp(s.timestamp, ot, op[:, 0])
        y = np.interp(s.timestamp, ot, op[:, 1])
        th = float(np.interp(s.timestamp, ot, c))
        th = (th + math.pi) % (2 * math.pi) - math.pi
        s.pose = np.array([x, y, th])
        s.odom_pose = s.pose.copy()
