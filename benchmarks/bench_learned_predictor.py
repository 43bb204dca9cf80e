"""Benchmark of the learned structure predictor against registration (run by hand).

    python benchmarks/bench_learned_predictor.py [--every 10] [--worlds office,gen:0] [--threads 1]
        [--predictor KEY=VALUE ...]

For each world (exact sensors, true poses, 0.05 m map coarsened to 0.1 m) and each
``PredictorConfig.method`` (registration, learned, both): prediction cost per call (mean, p95)
and amortised per scan (``--predictor``: further ``PredictorConfig`` overrides, as for
``pslam eval hitrate``), against the issue's budget of 20 ms/scan, with the network's share
(``predictor_learned``). torch runs on ``--threads`` CPU threads. Timings are wall-clock on
whatever machine runs it.
"""
from __future__ import annotations

import argparse
import os
import platform
from dataclasses import replace

from pslam.agent.prediction.predictor import PredictorConfig
from pslam.cli.common import script_overrides
from pslam.eval.hitrate import EvalConfig, evaluate_run
from pslam.eval.sources import expand_sources, load_source
from pslam.sim.options import dataclass_from


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--every", type=int, default=10, help="scans between predictor calls (default 10)")
    ap.add_argument("--worlds", default="office,gen:0", help="comma list of sources (default office,gen:0)")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    ap.add_argument("--predictor", nargs="+", default=[], metavar="KEY=VALUE",
                    help="further PredictorConfig overrides, e.g. gap_walls_m=1 learned_walls=false")
    args = ap.parse_args(argv)
    sets = script_overrides(PredictorConfig, args.predictor, "--predictor", "predictor")
    base = dataclass_from(PredictorConfig, sets, "predictor")
    import torch

    torch.set_num_threads(args.threads)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs, "
          f"torch {torch.__version__} on {args.threads} thread(s)")
    for src in expand_sources(args.worlds):
        run = load_source(src)
        for method in ("registration", "learned", "both"):
            config = EvalConfig(predict_every=args.every, offset=(1, 1) if run.world is not None else (0, 0),
                                predictor=replace(base, method=method))
            evaluate_run(run, config)                   # warm-up: numba compilation, torch kernels
            t = evaluate_run(run, config).timing
            net = 1000 * t.get("predictor_learned", 0.0) / max(t["predictor_calls"], 1)
            print(f"{run.name:>16} {method:>12}: {t['predict_ms_per_scan']:6.2f} ms/scan amortised "
                  f"({t['predict_ms_per_call']:.1f} ms/call mean, p95 {t['predict_call_ms_p95']:.1f}, network "
                  f"{net:.1f} ms/call; budget 20 ms/scan {'met' if t['predict_ms_per_scan'] <= 20 else 'NOT met'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
