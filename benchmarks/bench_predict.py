"""Benchmark of the structure predictor (run by hand).

    python benchmarks/bench_predict.py [--every 10] [--bf-targets 3] [--intel]

* the office world along its tour (exact sensors, true poses, 0.05 m map coarsened to 0.1 m):
  prediction cost per call (mean, median, p95, max), calls per scan and the amortised cost per
  scan, against the issue's budget of 20 ms/scan; a per-stage split;
* registration vs brute-force search (360 rotations × every integer translation) on a few of the
  office targets: Ψ and time of each, the speed ratio;
* with ``--intel``, the same cost figures on the Intel Research Lab log (corrected poses).

Timings are wall-clock on whatever machine runs it; the numbers in the issue's closing note say
which.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from pslam.agent.prediction.predictor import PredictorConfig
from pslam.eval.exactness import exactness_study
from pslam.eval.hitrate import EvalConfig, evaluate_run
from pslam.eval.prediction_runs import carmen_run, simulate_run


def _report(name, res, every):
    t = res.timing
    stages = {k[len("predictor_"):]: round(1000 * v / max(t["predictor_calls"], 1), 2)
              for k, v in t.items() if k.startswith("predictor_") and k not in ("predictor_calls", "predictor_total")}
    print(f"{name}: {t['scans']} scans, {t['predict_calls']} predictor calls (1 per {every} scans, "
          f"{t['calls_per_scan']:.3f} calls/scan)")
    print(f"  per call: mean {t['predict_ms_per_call']:.2f} ms, median {t['predict_call_ms_p50']:.2f} ms, "
          f"p95 {t['predict_call_ms_p95']:.2f} ms, max {t['predict_call_ms_max']:.2f} ms")
    print(f"  amortised: {t['predict_ms_per_scan']:.2f} ms/scan (budget 20 ms/scan: "
          f"{'met' if t['predict_ms_per_scan'] <= 20 else 'NOT met'})")
    print(f"  per-call stage means (ms): {json.dumps(stages)}")
    print(f"  mapping (OccupancyGrid.integrate_scan): {1000 * t['map_s'] / t['scans']:.2f} ms/scan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--every", type=int, default=10, help="scans between predictor calls (default 10)")
    ap.add_argument("--bf-targets", type=int, default=3, help="targets for the brute-force comparison (default 3)")
    ap.add_argument("--intel", action="store_true", help="also time the Intel log")
    args = ap.parse_args(argv)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs, "
          f"numba threads {os.environ.get('NUMBA_NUM_THREADS', 'default')}")
    run = simulate_run("office")
    config = EvalConfig(predict_every=args.every, predictor=PredictorConfig())
    evaluate_run(run, config)                          # warm-up: numba compilation, caches
    res = evaluate_run(run, config, keep_snapshots=args.bf_targets > 0)
    _report("office", res, args.every)
    if args.bf_targets > 0:
        t0 = time.perf_counter()
        ex = exactness_study(res, args.bf_targets, np.random.default_rng(0))
        s = ex["summary"]
        print(f"registration vs brute force ({s['targets']} office targets, {s['rotations']}, "
              f"{time.perf_counter() - t0:.0f} s):")
        for r in ex["rows"]:
            print(f"  step {r['step']:5d}: Ψ_reg {r['psi_reg']:.3f} in {r['reg_ms']:.1f} ms, "
                  f"Ψ_bf {r['psi_bf']:.3f} in {r['bf_ms']:.0f} ms")
        print(f"  speed ratio (total brute-force time / total registration time): {s['speedup_total']:.0f}x; "
              f"Ψ_reg / Ψ_bf mean {s['ratio_mean']:.3f}")
    if args.intel:
        from pslam.io.datasets import find_dataset
        log = carmen_run(find_dataset("intel-corrected.log.gz"))
        lcfg = EvalConfig(predict_every=args.every, offset=(0, 0), predictor=PredictorConfig())
        _report("intel", evaluate_run(log, lcfg), args.every)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
