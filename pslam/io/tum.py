"""TUM trajectory files: one pose per line, ``timestamp x y z qx qy qz qw``.

pslam trajectories are planar: ``z = 0`` and the quaternion is a pure rotation about z
(``qz = sin(theta/2)``, ``qw = cos(theta/2)``). Reading accepts any unit quaternion and keeps its
yaw (a nearly unit one is normalised with a warning, a zero or clearly non-unit one is an error
naming the line: see :func:`read_tum`). Lines that are empty or start with ``#`` are ignored.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pslam.io.atomic import write_text_atomic
from pslam.io.strict_parse import read_text_strict

#: A quaternion whose norm is within this of 1 is used as it is (rounding of 5 or more printed digits).
QUAT_SILENT = 1e-5
#: Within this of 1 a quaternion is normalised with a warning; farther off it is an error.
QUAT_TOLERANCE = 1e-3


class TumFormatError(ValueError):
    """A TUM file is malformed; the message names the file and line."""


class TumWarning(UserWarning):
    """Some poses of a TUM file needed a repair (quaternions normalised)."""


@dataclass
class Trajectory:
    """Time-stamped planar poses: ``timestamps`` (N,) float64 seconds, ``poses`` (N, 3) ``x y theta``."""

    timestamps: np.ndarray
    poses: np.ndarray

    def __post_init__(self):
        self.timestamps = np.asarray(self.timestamps, np.float64).reshape(-1)
        self.poses = np.asarray(self.poses, np.float64).reshape(-1, 3)
        if len(self.timestamps) != len(self.poses):
            raise ValueError(f"{len(self.timestamps)} timestamps but {len(self.poses)} poses")

    def __len__(self) -> int:
        return len(self.timestamps)


def yaw_from_quaternion(qx, qy, qz, qw):
    """Yaw (rotation about z, radians) of quaternion(s) ``(qx, qy, qz, qw)``."""
    qx, qy, qz, qw = (np.asarray(v, np.float64) for v in (qx, qy, qz, qw))
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM trajectory; raises :class:`TumFormatError` naming the first bad line.

    Quaternions: within :data:`QUAT_SILENT` of unit length they are used as they are (printed
    digits); within :data:`QUAT_TOLERANCE` they are normalised, with one :class:`TumWarning` counting
    them; a zero or farther-off quaternion is an error naming its line (it is no rotation, and a
    yaw read from it would be arbitrary). A binary or non-UTF-8 file is an error naming the file.
    """
    path = Path(path)
    ts, poses = [], []
    try:
        text = read_text_strict(path)
    except OSError as e:
        raise TumFormatError(f"{path}: cannot read: {e.strerror or e}") from None
    except ValueError as e:                         # NUL bytes or not UTF-8
        raise TumFormatError(f"{e}".replace("not a text file", "not a TUM text file")) from None
    renormalised = []
    for lineno, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        if len(parts) != 8:
            raise TumFormatError(f"{path}:{lineno}: expected 8 fields "
                                 f"'timestamp x y z qx qy qz qw', got {len(parts)}")
        try:
            v = [float(p) for p in parts]
        except ValueError:
            raise TumFormatError(f"{path}:{lineno}: non-numeric field in {s!r}") from None
        if not all(np.isfinite(v)):
            raise TumFormatError(f"{path}:{lineno}: non-finite value in {s!r}")
        q = np.array(v[4:8])
        norm = float(np.linalg.norm(q))
        if norm == 0.0:
            raise TumFormatError(f"{path}:{lineno}: zero quaternion (qx qy qz qw all 0): no rotation")
        if abs(norm - 1.0) > QUAT_TOLERANCE:
            raise TumFormatError(f"{path}:{lineno}: quaternion (qx qy qz qw) has norm {norm:.6g}, not a rotation "
                                 f"(a unit quaternion within {QUAT_TOLERANCE:g} is expected)")
        if abs(norm - 1.0) > QUAT_SILENT:
            renormalised.append(lineno)
        ts.append(v[0])
        poses.append((v[1], v[2], float(yaw_from_quaternion(*(q / norm)))))
    if not ts:
        raise TumFormatError(f"{path}: no poses")
    if renormalised:
        warnings.warn(f"{path}: {len(renormalised)} quaternion(s) off unit length by more than {QUAT_SILENT:g} "
                      f"normalised (first: line {renormalised[0]})", TumWarning, stacklevel=2)
    return Trajectory(np.array(ts), np.array(poses))


def write_tum(path: str | Path, timestamps, poses) -> Path:
    """Write planar ``poses`` (N, 3) with ``timestamps`` (N,) as a TUM file; returns the path."""
    traj = Trajectory(timestamps, poses)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    half = 0.5 * traj.poses[:, 2]
    qz, qw = np.sin(half), np.cos(half)
    lines = [f"{t:.6f} {x:.6f} {y:.6f} 0 0 0 {z:.9f} {w:.9f}\n"
             for t, (x, y, _), z, w in zip(traj.timestamps, traj.poses, qz, qw)]
    return write_text_atomic(path, "".join(lines))
