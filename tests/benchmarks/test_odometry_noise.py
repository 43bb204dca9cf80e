"""benchmarks/odometry_noise.py: with seed 0 it writes the data sets' own noisy log; another seed
gives another drift of the same size."""
import gzip
import importlib.util
from pathlib import Path

import numpy as np

_path = Path(__file__).resolve().parents[2] / "benchmarks" / "odometry_noise.py"
_spec = importlib.util.spec_from_file_location("odometry_noise", _path)
noise = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(noise)


def _odom(path):
    with gzip.open(path, "rt") as f:
        return np.array([[float(v) for v in line.split()[1:4]] for line in f if line.startswith("ODOM")])


def test_seed_0_reproduces_the_data_sets_noisy_log_and_seed_1_drifts_alike(carmen_dir, tmp_path):
    src = carmen_dir / "edmonton-corrected.log.gz"
    out = noise.write_noisy(src, tmp_path / "edmonton-noisy.log.gz", 0)
    with gzip.open(out, "rt") as a, gzip.open(carmen_dir / "edmonton-noisy.log.gz", "rt") as b:
        assert a.read() == b.read()
    other = noise.write_noisy(src, tmp_path / "edmonton-noisy-1.log.gz", 1)
    true, d0, d1 = _odom(src), _odom(out), _odom(other)
    e0, e1 = np.hypot(*(d0 - true)[:, :2].T), np.hypot(*(d1 - true)[:, :2].T)
    assert not np.allclose(d0, d1)
    assert 0.2 < e1.max() / e0.max() < 5.0          # the same model: drift of the same order
    assert not list(tmp_path.glob("*.part"))
