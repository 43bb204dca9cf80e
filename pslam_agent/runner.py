"""Drive an :class:`~pslam_agent.rbpf.RBPF` over a CARMEN log (used by the CLI, tests, benchmarks)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .rbpf import RBPF, RBPFConfig


@dataclass
class RunResult:
    """A finished run: the filter, its final best trajectory, timing."""

    slam: RBPF
    timestamps: np.ndarray
    poses: np.ndarray
    online_poses: np.ndarray
    odometry: np.ndarray
    seconds: float
    n_scans: int
    extra: dict = field(default_factory=dict)

    @property
    def ms_per_scan(self) -> float:
        return 1000.0 * self.seconds / max(self.n_scans, 1)


def run_log(log, config: RBPFConfig | None = None, seed: int = 0, max_scans: int | None = None,
            progress=None) -> RunResult:
    """Run SLAM over the scans of a :class:`pslam_io.carmen.CarmenLog` (laser pose = robot pose:
    the filter estimates the laser's trajectory, which is what the reference TUM files hold)."""
    scans = log.scans if max_scans is None else log.scans[:max_scans]
    slam = RBPF(config, seed=seed)
    angles_cache = {}
    t0 = time.perf_counter()
    for s in scans:
        key = (len(s.ranges), s.angle_min, s.angle_increment)
        a = angles_cache.get(key)
        if a is None:
            a = angles_cache[key] = s.angles
        slam.process(s.pose, s.ranges, a, s.max_range, s.timestamp)
        if progress is not None:
            progress(1)
    dt = time.perf_counter() - t0
    ts, poses = slam.trajectory()
    _, online = slam.online_trajectory()
    odo = np.array([s.pose for s in scans]).reshape(-1, 3)
    return RunResult(slam, ts, poses, online, odo, dt, len(scans))
