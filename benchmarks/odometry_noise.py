#!/usr/bin/env python3
"""Drifted odometry for a corrected CARMEN log, under any seed: a held-out split of odometry noise.

    python benchmarks/odometry_noise.py IN-corrected.log.gz OUT-noisy.log.gz --seed 1

The data sets' ``*-noisy`` logs were made from the ``*-corrected`` ones with one seed (0) of the
drift model their README states: each true pose increment between consecutive ODOM / FLASER
messages, in file order, is corrupted with the odometry motion model of Probabilistic Robotics
(Thrun, Burgard, Fox 2005, table 5.6: alphas 0.02, 0.005, 0.02, 0.005), plus a 0.5 % over-count of
distance and a heading drift of 0.1 deg per metre, and the corrupted poses are written into ODOM
and into FLASER's two pose fields. Tuning the back end on seed 0 alone fits one realisation of that
drift; this writes the same model under another seed, so that a benchmark can be run on drifts it
was not tuned on (``bench_loop_closure.py --noise-seed``). With seed 0 the output is the data sets'
``*-noisy`` log, line for line (``tests/benchmarks/test_odometry_noise.py``). The reference
(``*-ref.tum``, the true laser poses) does not depend on the seed.
"""
from __future__ import annotations

import argparse
import gzip
import math
from pathlib import Path

import numpy as np

ALPHA = (0.02, 0.005, 0.02, 0.005)   # rot/rot, rot/trans (rad/m), trans/trans, trans/rot (m/rad)
SCALE = 1.005                        # systematic over-count of distance
DRIFT = math.radians(0.1)            # systematic heading drift per metre travelled


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def noisy_lines(lines, seed: int):
    """Yield the lines of a corrected log with its ODOM / FLASER poses drifted (module docstring);
    other lines unchanged, NEFF lines dropped."""
    rng = np.random.default_rng(seed)
    a1, a2, a3, a4 = ALPHA
    prev = noisy = None
    for line in lines:
        t = line.split()
        if not t or t[0] not in ("ODOM", "FLASER"):
            if t and t[0] != "NEFF":
                yield line
            continue
        i = 1 if t[0] == "ODOM" else 2 + int(t[1])
        true = tuple(map(float, t[i:i + 3]))
        if prev is None:
            noisy = true
        else:
            dx, dy = true[0] - prev[0], true[1] - prev[1]
            trans = math.hypot(dx, dy)
            rot1 = _wrap(math.atan2(dy, dx) - prev[2]) if trans > 0.01 else 0.0
            if abs(rot1) > math.pi / 2:          # driving backwards: a small turn, a negative translation
                rot1, trans = _wrap(rot1 - math.pi), -trans
            rot2 = _wrap(true[2] - prev[2] - rot1)
            r1 = rot1 + rng.normal(0, a1 * abs(rot1) + a2 * abs(trans))
            tr = SCALE * trans + rng.normal(0, a3 * abs(trans) + a4 * (abs(rot1) + abs(rot2)))
            r2 = rot2 + rng.normal(0, a1 * abs(rot2) + a2 * abs(trans)) + DRIFT * abs(trans)
            x, y, th = noisy
            noisy = (x + tr * math.cos(th + r1), y + tr * math.sin(th + r1), _wrap(th + r1 + r2))
        prev = true
        pose = [f"{v:.6f}" for v in noisy]
        t[i:i + 3 if t[0] == "ODOM" else i + 6] = pose if t[0] == "ODOM" else pose + pose
        yield " ".join(t) + "\n"


def write_noisy(src, dst, seed: int) -> Path:
    """Write ``src`` (a corrected log, plain or gzip) with drifted odometry to ``dst`` (gzip when it
    ends in ``.gz``) and return ``dst``."""
    src, dst = Path(src), Path(dst)
    opener = gzip.open if src.suffix == ".gz" else open
    out_open = gzip.open if dst.suffix == ".gz" else open
    tmp = dst.with_name(dst.name + ".part")
    with opener(src, "rt") as f, out_open(tmp, "wt") as out:
        out.writelines(noisy_lines(f, seed))
    tmp.replace(dst)
    return dst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if not Path(a.src).is_file():
        raise SystemExit(f"{a.src}: no such file")
    if a.seed < 0:
        raise SystemExit(f"--seed must be >= 0, got {a.seed}")
    write_noisy(a.src, a.dst, a.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
