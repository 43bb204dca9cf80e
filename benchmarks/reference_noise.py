#!/usr/bin/env python3
"""How much of the RPE against ``*-ref.tum`` is the reference's own error?

    python benchmarks/reference_noise.py [--logs intel,freiburg-079] [--particles 30] [--seed 0]
                                         [--estimate LOG=PATH.tum ...] [--beam-step 2]
                                         [--out out/reference_noise.json]

The references are GMapping's corrected poses of the same laser scans, not ground truth. Two
measurements bound their error without any ground truth:

1. **Stationary intervals.** In a ``*-corrected`` log, the time-stamped ODOM message before each
   FLASER is the previous corrected pose plus the robot's *raw* odometry since then. Between scans
   where that raw increment is below 2 mm and 0.1 deg the wheels did not turn. There the reference
   should stand still, and scan-to-scan ICP (below) shows the scans do; the reference's increments
   there are its own per-scan jitter. A lag-1 correlation of consecutive increments near -0.5 means
   white per-pose noise of standard deviation ``rms / sqrt(2)``.
2. **Three-cornered hat** (the clock-stability method) over the RPE pairs (each scan and the first
   later scan >= 1 m of reference path away): three estimates of each pair's relative pose —
   the reference, the SLAM estimate, and point-to-line ICP between the pair's two scans started
   from the SLAM estimate — give three pairwise discrepancies, from which each estimate's own
   error variance follows if their errors are independent:
   ``var(ref) = (var(ref - slam) + var(ref - icp) - var(slam - icp)) / 2`` and so on. Robust
   standard deviations (1.4826 MAD) over the pairs where all three agree to 5 deg / 0.3 m (ICP
   fails on pairs with little overlap). Shared errors of SLAM and ICP (the same scans) are booked
   to the reference, and shared errors of the reference and SLAM (SLAM follows the odometry, which
   is the reference's increments plus noise) to ICP, so a negative variance means "correlated".

From the reference's relative-pose sd the script gives the RPE that an *error-free* estimate would
score against the reference: ``E|N(0, sd_th^2)|`` and the mean norm of ``N(0, diag(sd_x^2, sd_y^2))``
(seeded Monte Carlo), comparable with the issue's RPE targets. Data sets are read from
``<repo>/../shared/datasets/carmen``.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "datasets" / "carmen"
sys.path.insert(0, str(ROOT))

from pslam.agent.slam.measurement_model import MeasurementConfig, scan_points  # noqa: E402
from pslam.eval.metrics import associate, relative_motion, rpe, rpe_pairs  # noqa: E402
from pslam.io.carmen import read_carmen  # noqa: E402
from pslam.io.tum import read_tum  # noqa: E402

STILL_XY = 0.002           # m: raw odometry increment below which the wheels did not turn
STILL_THETA = math.radians(0.1)


def endpoints(scan, beam_step: int) -> np.ndarray:
    """Laser-frame endpoints ``(M, 2)``, in beam order, of every ``beam_step``-th return between
    0.1 and 20 m."""
    return scan_points(scan.ranges, scan.angles, scan.max_range,
                       MeasurementConfig(min_range=0.1, max_match_range=20.0, beam_step=beam_step))


def _normals(points: np.ndarray, max_gap: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals of a scan's endpoints (in beam order) from their two neighbours, and a mask of
    the points whose neighbours are within ``max_gap`` m (on the same surface)."""
    prev, nxt = np.roll(points, 1, axis=0), np.roll(points, -1, axis=0)
    t = nxt - prev
    ok = (np.hypot(*(nxt - points).T) < max_gap) & (np.hypot(*(points - prev).T) < max_gap)
    ok[0] = ok[-1] = False
    n = np.stack([-t[:, 1], t[:, 0]], axis=1)
    n /= np.maximum(np.hypot(n[:, 0], n[:, 1]), 1e-12)[:, None]
    return n, ok


def icp(target: np.ndarray, source: np.ndarray, start, iterations: int = 40, keep: float = 0.7) -> np.ndarray:
    """Point-to-line ICP: the pose ``(x, y, theta)`` of the source scan's frame in the target scan's
    frame, from ``start``. Both point sets are ``(M, 2)`` endpoints in beam order. Each iteration
    pairs every source point with its nearest target point that has a normal (brute force), keeps
    the closest ``keep`` fraction (and every pair within 5 cm), and solves the linearised
    point-to-line least squares ``sum (n . (R p + t - q))^2`` for a small correction."""
    normals, ok = _normals(target)
    q_all, n_all = target[ok], normals[ok]
    x = np.asarray(start, np.float64).copy()
    for _ in range(iterations):
        c, s = math.cos(x[2]), math.sin(x[2])
        moved = source @ np.array([[c, s], [-s, c]]) + x[:2]
        d2 = ((moved[:, None, :] - q_all[None, :, :]) ** 2).sum(-1)
        j = d2.argmin(1)
        d = np.sqrt(d2[np.arange(len(moved)), j])
        use = d <= max(0.05, float(np.quantile(d, keep)))
        p, q, n = moved[use], q_all[j[use]], n_all[j[use]]
        # residual n.(p + dt + dth * perp(p - x) - q); perp rotates by +90 deg about the source origin
        r = p - x[:2]
        jac = np.stack([n[:, 0], n[:, 1], n[:, 0] * -r[:, 1] + n[:, 1] * r[:, 0]], axis=1)
        res = ((p - q) * n).sum(1)
        step = np.linalg.lstsq(jac.T @ jac + 1e-9 * np.eye(3), -jac.T @ res, rcond=None)[0]
        x = np.array([x[0] + step[0], x[1] + step[1], x[2] + step[2]])
        if math.hypot(step[0], step[1]) < 1e-6 and abs(step[2]) < 1e-7:
            break
    x[2] = (x[2] + math.pi) % (2 * math.pi) - math.pi
    return x


def _wrap_rel(d: np.ndarray) -> np.ndarray:
    d = np.array(d, np.float64)
    d[:, 2] = (d[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return d


def robust_sd(x: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


def three_cornered_hat(sd_ab, sd_ac, sd_bc) -> dict:
    """Own error variances of three estimates a, b, c from the standard deviations of their pairwise
    differences, assuming independent errors: ``{"reference": var_a, "estimate": var_b, "icp": var_c}``
    (negative where the assumption fails, i.e. two of them share errors)."""
    vab, vac, vbc = (np.asarray(v, np.float64) ** 2 for v in (sd_ab, sd_ac, sd_bc))
    return {"reference": (vab + vac - vbc) / 2, "estimate": (vab + vbc - vac) / 2, "icp": (vac + vbc - vab) / 2}


def stationary(corrected_path: Path) -> np.ndarray:
    """``still[k]``: the robot's raw odometry did not move between scan ``k`` and ``k + 1``."""
    log = read_carmen(corrected_path)
    lines = np.array([o.line for o in log.odometry])
    stamped = np.array([o.timestamp != 0.0 for o in log.odometry])
    poses = np.array([o.pose for o in log.odometry]).reshape(-1, 3)
    still = np.zeros(len(log.scans) - 1, bool)
    for k in range(len(log.scans) - 1):
        a, b = log.scans[k].line, log.scans[k + 1].line
        m = np.nonzero((lines > a) & (lines < b) & stamped)[0]
        if len(m) == 0:
            continue
        raw = relative_motion(np.stack([log.scans[k].pose, poses[m[-1]]]), np.array([0]), np.array([1]))[0]
        still[k] = math.hypot(raw[0], raw[1]) < STILL_XY and abs(raw[2]) < STILL_THETA
    return still


def perfect_estimate_rpe(sd_x: float, sd_y: float, sd_th: float, seed: int = 0) -> tuple[float, float]:
    """Mean RPE (m, deg) of an error-free estimate against a reference whose 1 m relative poses
    carry independent zero-mean Gaussian errors of these standard deviations (m, m, rad)."""
    rng = np.random.default_rng(seed)
    e = rng.standard_normal((200_000, 2)) * [max(sd_x, 0.0), max(sd_y, 0.0)]
    return float(np.hypot(e[:, 0], e[:, 1]).mean()), math.degrees(max(sd_th, 0.0) * math.sqrt(2 / math.pi))


def analyse(name: str, estimate: Path | None, particles: int, seed: int, beam_step: int) -> dict:
    from tqdm import tqdm

    noisy = read_carmen(DATA / f"{name}-noisy.log.gz")
    ref = read_tum(DATA / f"{name}-ref.tum")
    if estimate is None:
        from pslam.agent.slam.rbpf import RBPFConfig
        from pslam.eval.runs import run_log
        with tqdm(total=len(noisy.scans), desc=f"SLAM {name}", unit="scan") as bar:
            run = run_log(noisy, RBPFConfig(n_particles=particles), seed=seed, progress=bar.update)
        t_est, est = run.timestamps, run.poses
        source = f"RBPF {particles} particles, seed {seed}"
    else:
        tr = read_tum(estimate)
        t_est, est = tr.timestamps, tr.poses
        source = str(estimate)
    t_scan = noisy.scan_timestamps()
    ie, ir = associate(t_est, ref.timestamps)
    isc, ir2 = associate(t_scan, ref.timestamps)
    common = np.intersect1d(ir, ir2)
    E = est[ie[np.searchsorted(ir, common)]]
    R = ref.poses[common]
    scans = [noisy.scans[k] for k in isc[np.searchsorted(ir2, common)]]
    out = {"log": name, "estimate": source, "poses": int(len(common))}
    tr_, rr_, _ = rpe(E, R)
    out["rpe_estimate"] = {"trans_m": tr_, "rot_deg": rr_}

    # 1. stationary intervals
    still = stationary(DATA / f"{name}-corrected.log.gz")
    still = still[common[:-1]] & (np.diff(common) == 1)    # reference row k = scan k of the log
    k = np.nonzero(still)[0]
    st = {"intervals": int(len(k))}
    if len(k) >= 10:
        d_ref = relative_motion(R, k, k + 1)
        d_est = relative_motion(E, k, k + 1)
        d_icp = np.array([icp(endpoints(scans[i], 1), endpoints(scans[i + 1], 1), np.zeros(3))
                          for i in tqdm(k, desc=f"ICP {name} stationary", unit="pair", leave=False)])
        pair = still[:-1] & still[1:]
        kk = np.nonzero(pair)[0]
        lag1 = [float(np.corrcoef(relative_motion(R, kk, kk + 1)[:, j], relative_motion(R, kk + 1, kk + 2)[:, j])[0, 1])
                for j in range(3)] if len(kk) > 10 else [float("nan")] * 3
        for lab, d in (("reference", d_ref), ("estimate", d_est), ("icp", d_icp)):
            st[lab] = {"rms_x_mm": 1e3 * float(np.sqrt(np.mean(d[:, 0] ** 2))),
                       "rms_y_mm": 1e3 * float(np.sqrt(np.mean(d[:, 1] ** 2))),
                       "rms_th_deg": math.degrees(float(np.sqrt(np.mean(d[:, 2] ** 2)))),
                       "median_abs_th_deg": math.degrees(float(np.median(np.abs(d[:, 2]))))}
        st["reference_lag1_corr_xyth"] = lag1
        st["white_pose_sd"] = {"x_mm": st["reference"]["rms_x_mm"] / math.sqrt(2),
                               "y_mm": st["reference"]["rms_y_mm"] / math.sqrt(2),
                               "th_deg": st["reference"]["rms_th_deg"] / math.sqrt(2)}
    out["stationary"] = st

    # 2. three-cornered hat over the RPE pairs
    i, j = rpe_pairs(R)
    d_ref, d_est = relative_motion(R, i, j), relative_motion(E, i, j)
    pts = [endpoints(s, beam_step) for s in scans]
    d_icp = np.array([icp(pts[a], pts[b], d_est[n]) for n, (a, b) in
                      enumerate(tqdm(list(zip(i, j)), desc=f"ICP {name} 1 m pairs", unit="pair", leave=False))])
    diffs = {"ref-est": _wrap_rel(d_ref - d_est), "ref-icp": _wrap_rel(d_ref - d_icp),
             "est-icp": _wrap_rel(d_est - d_icp)}
    good = np.ones(len(i), bool)
    for d in diffs.values():
        good &= (np.abs(d[:, 2]) < math.radians(5)) & (np.hypot(d[:, 0], d[:, 1]) < 0.3)
    own = three_cornered_hat(*(np.array([robust_sd(d[good, c]) for c in range(3)]) for d in diffs.values()))
    signed = lambda x: float(np.sign(x) * np.sqrt(abs(x)))  # noqa: E731
    hat = {"pairs": int(len(i)), "pairs_used": int(good.sum())}
    for lab, var in own.items():
        hat[lab] = {"sd_x_mm": 1e3 * signed(var[0]), "sd_y_mm": 1e3 * signed(var[1]),
                    "sd_th_deg": math.degrees(signed(var[2]))}
    sx, sy, sth = (signed(var) for var in own["reference"])
    t_floor, r_floor = perfect_estimate_rpe(sx, sy, sth, seed)
    hat["error_free_estimate_rpe"] = {"trans_m": t_floor, "rot_deg": r_floor}
    out["three_cornered_hat_1m"] = hat
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", default="intel,freiburg-079")
    ap.add_argument("--particles", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--estimate", nargs="*", default=[], metavar="LOG=PATH.tum",
                    help="score these TUM trajectories instead of running the filter")
    ap.add_argument("--beam-step", type=int, default=2, help="every k-th beam for the 1 m pair ICP")
    ap.add_argument("--out", default=str(ROOT / "out" / "reference_noise.json"))
    a = ap.parse_args()
    if not DATA.is_dir():
        print(f"data sets not found at {DATA}", file=sys.stderr)
        return 1
    given = {}
    for item in a.estimate:
        key, sep, path = item.partition("=")
        if not sep or not Path(path).is_file():
            print(f"--estimate {item!r}: expected LOG=PATH.tum with an existing file", file=sys.stderr)
            return 2
        given[key] = Path(path)
    rows = [analyse(n, given.get(n), a.particles, a.seed, a.beam_step) for n in a.logs.split(",")]
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1))
    for r in rows:
        st, hat = r["stationary"], r["three_cornered_hat_1m"]
        print(f"\n## {r['log']} (estimate: {r['estimate']}; its RPE {r['rpe_estimate']['trans_m']:.4f} m "
              f"{r['rpe_estimate']['rot_deg']:.3f} deg)")
        if "reference" in st:
            print(f"stationary intervals (raw odometry < {1e3 * STILL_XY:.0f} mm, "
                  f"< {math.degrees(STILL_THETA):.1f} deg): {st['intervals']}")
            for lab in ("reference", "estimate", "icp"):
                s = st[lab]
                print(f"  {lab:9s} increments rms x {s['rms_x_mm']:5.1f} mm  y {s['rms_y_mm']:5.1f} mm  "
                      f"th {s['rms_th_deg']:.3f} deg (median |th| {s['median_abs_th_deg']:.3f})")
            corr = " / ".join(f"{c:+.2f}" for c in st["reference_lag1_corr_xyth"])
            print(f"  reference lag-1 correlation x / y / th: {corr}")
        else:
            print(f"stationary intervals: {st['intervals']} (too few to analyse)")
        print(f"three-cornered hat, 1 m relative poses ({hat['pairs_used']} of {hat['pairs']} pairs), own error sd:")
        for lab in ("reference", "estimate", "icp"):
            s = hat[lab]
            print(f"  {lab:9s} x {s['sd_x_mm']:6.1f} mm  y {s['sd_y_mm']:6.1f} mm  th {s['sd_th_deg']:6.3f} deg")
        f = hat["error_free_estimate_rpe"]
        print(f"  an error-free estimate would score RPE {f['trans_m']:.4f} m {f['rot_deg']:.3f} deg "
              "against the reference")
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
