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
    kept in :attr:`CarmenLog.params` (``robot_front_laser_max`` sets FLASER's max range).

Timestamps are the *logger* timestamp (the last field), which is what the reference TUM files of
``shared/datasets`` use. Lines that cannot be parsed (truncated, non-numeric, wrong field count) are
counted and reported once through :func:`warnings.warn` with their line numbers; every other line is
still used.

Scans stay in file order, whatever their time stamps say: ``belgioioso`` carries one constant time
stamp on every message and ``infinite-corridor``'s clock runs *backwards* over the whole log
(-0.45, -0.91, -1.34, ... s); sorting by time stamp would reverse that log.
:func:`pslam.eval.metrics.match_poses` matches such logs to a reference by order.
"""
from __future__ import annotations

import gzip
import math
import warnings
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
    odometry pose at the same time. ``ranges`` are metres; values ``>= max_range`` mean no return.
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


def _open_text(path: Path):
    with open(path, "rb") as f:
        magic = f.read(2)
    if magic == b"\x1f\x8b":
        return gzip.open(path, "rt", errors="replace")
    return open(path, errors="replace")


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
    except (OSError, EOFError, gzip.BadGzipFile) as e:
        if not log.scans:
            raise CarmenFormatError(f"{path}: cannot read: {e}") from None
        log.malformed.append((-1, f"read error after {len(log.scans)} scans: {e}"))
    if not log.scans:
        raise CarmenFormatError(f"{path}: no laser messages (FLASER/ROBOTLASER1/RAWLASER) found")
    if max_range is not None:
        for s in log.scans:
            s.max_range = float(max_range)
    _fill_missing_poses(log)
    if log.malformed:
        nums = [str(n) for n, _ in log.malformed]
        shown = ", ".join(nums[:20]) + (", ..." if len(nums) > 20 else "")
        warnings.warn(f"{path}: skipped {len(log.malformed)} malformed line(s): {shown} "
                      f"(first: line {log.malformed[0][0]}: {log.malformed[0][1]})",
                      CarmenLogWarning, stacklevel=2)
    return log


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
