"""``pslam predict`` and ``pslam eval``: run the structure predictor and measure its hit rate.

    pslam predict WORLD_OR_LOG --out DIR     map a route (or a log) with known poses, predict,
                                             write predict.png, hitrate.md, metrics.json
    pslam eval hitrate   [--worlds ...]      one hit-rate table over several worlds / seeds / logs
                         [--compare SPEC ...] with several predictors side by side
    pslam eval threshold [--worlds ...]      the same, pooled, for several Ψ thresholds
    pslam eval exactness [--worlds ...]      registration vs brute-force search on sampled targets

A source is a built-in world name (``office``, ``l_corridor``), a world or ROS map YAML, ``gen:N``
(the procedural office of seed N; ``gen:0-4`` expands to five in ``eval``), the name of a
corrected log of the data sets (``intel``, ``freiburg-079``, ``infinite-corridor``, ``edmonton``,
``belgioioso``: ``carmen/NAME-corrected.log.gz``, found by :mod:`pslam.io.datasets`) or a CARMEN log path.
"""
from __future__ import annotations

import numpy as np

from pslam.cli.common import add_overwrite_option, write_outputs, writes_out
from pslam.eval.sources import expand_sources, load_source
from pslam.experiments.engine import add_executor_options
from pslam.io.json_out import json_safe, to_json


def _eval_config(args, log: bool, psi: float | None = None):
    from pslam.cli.common import CommandError, predictor_overrides
    from pslam.eval.hitrate import hitrate_config

    try:
        return hitrate_config(every=args.every, psi=args.psi if psi is None else psi, window=args.window,
                              include_walls=args.include_walls, predictor=predictor_overrides(args.predictor),
                              phase=args.phase, log=log)
    except ValueError as e:
        raise CommandError(str(e)) from None


def _common(p) -> None:
    p.add_argument("--every", type=int, default=10, help="scans between predictor calls (default: 10)")
    p.add_argument("--psi", type=float, default=None, help="Ψ threshold (default: the predictor's)")
    p.add_argument("--window", type=float, default=None, help="target window side d_s in metres (default: 6)")
    p.add_argument("--route", default=None, help="world route name (default: 'tour', else the first)")
    p.add_argument("--max-steps", type=int, default=8000, help="simulation steps at most (default: 8000)")
    p.add_argument("--max-scans", type=int, default=None, help="log scans at most (default: all)")
    p.add_argument("--stride", type=int, default=1, help="use every k-th log scan (default: 1)")
    p.add_argument("--phase", type=int, choices=(0, 1), default=None,
                   help="coarse-grid phase in map cells (default: 1 for simulated worlds, 0 for logs)")
    p.add_argument("--include-walls", action="store_true",
                   help="also target walls next to unknown space (predict beyond walls)")
    p.add_argument("--predictor", nargs="+", default=[], metavar="KEY=VALUE",
                   help="further PredictorConfig overrides, e.g. chain=true ends_fallback=true")


def register(sub) -> None:
    p = sub.add_parser("predict", help="predict unexplored structure along a route or log; PNG + hit rates",
                       description="Map a simulated route (exact sensors, true poses) or a CARMEN log "
                                   "(its corrected poses), run the P-SLAM structure predictor as the map "
                                   "grows and score its predictions against later scans and ground truth.")
    p.add_argument("source", nargs="?", default="office",
                   help="world, gen:N, a data-set log name (intel, edmonton, ...) or a CARMEN log path "
                        "(default: office)")
    p.add_argument("--out", default="out/predict", help="output folder (default: out/predict)")
    add_overwrite_option(p)
    p.add_argument("--scale", type=int, default=3, help="PNG pixels per cell (default: 3)")
    _common(p)
    p.set_defaults(handler=run_predict)

    e = sub.add_parser("eval", help="hit-rate tables over several worlds, seeds and logs")
    esub = e.add_subparsers(dest="what", metavar="WHAT")
    esub.required = True
    h = esub.add_parser("hitrate", help="one hit-rate table over sources")
    h.add_argument("--worlds", default="office,l_corridor,gen:0-4,intel", help="comma list of sources "
                   "(default: office,l_corridor,gen:0-4,intel)")
    h.add_argument("--out", default=None, help="also write table.md and metrics.json here")
    add_overwrite_option(h)
    _common(h)
    h.add_argument("--compare", nargs="+", default=None, metavar="SPEC",
                   help="predictors side by side on the same runs: each SPEC a comma list of KEY=VALUE "
                        "applied on top of --predictor ('default' for none), e.g. method=registration "
                        "method=learned method=learned,learned_walls=false,gap_walls_m=2")
    add_executor_options(h)
    h.set_defaults(handler=run_eval_hitrate)
    t = esub.add_parser("threshold", help="pooled hit rates for several Ψ thresholds")
    t.add_argument("--worlds", default="office,gen:0-4", help="comma list of sources (default: office,gen:0-4)")
    t.add_argument("--values", default="0.5,0.6,0.7,0.8,0.9", help="Ψ thresholds (default: 0.5,...,0.9)")
    t.add_argument("--out", default=None, help="also write threshold.md and threshold.json here")
    add_overwrite_option(t)
    _common(t)
    t.set_defaults(handler=run_eval_threshold)
    x = esub.add_parser("exactness", help="registration vs brute-force search (Ψ and time)")
    x.add_argument("--worlds", default="office,gen:0-2", help="comma list of sources (default: office,gen:0-2)")
    x.add_argument("--targets", type=int, default=10, help="targets sampled per source (default: 10)")
    x.add_argument("--rot-step", type=float, default=1.0, help="brute-force rotation step, degrees (default: 1)")
    x.add_argument("--subcell", type=int, default=1, help="brute-force translation step 1/K cell (default: 1)")
    x.add_argument("--seed", type=int, default=0, help="seed of the target sampling (default: 0)")
    x.add_argument("--out", default=None, help="also write exactness.md and exactness.json here")
    add_overwrite_option(x)
    _common(x)
    x.set_defaults(handler=run_eval_exactness)


def _bar(total: int, desc: str):
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit="scan", leave=False)


def _evaluate(source: str, args, psi: float | None = None, keep_snapshots: bool = False):
    from pslam.eval.hitrate import evaluate_run

    run = load_source(source, max_scans=args.max_scans, stride=args.stride, max_steps=args.max_steps,
                      route=args.route)
    config = _eval_config(args, run.world is None, psi)
    with _bar(len(run), f"predict {run.name}") as bar:
        res = evaluate_run(run, config, progress=bar.update, keep_snapshots=keep_snapshots)
    return res


@writes_out("predict")
def run_predict(args, run) -> int:
    from pslam.eval.tables import table_header, table_row
    from pslam.eval.visualize import render_overlay
    from pslam.io.atomic import write_image_atomic, write_text_atomic

    res = _evaluate(args.source, args)
    out = run.staging
    write_image_atomic(out / "predict.png", render_overlay(res, max(1, args.scale)))
    table = table_header() + "\n" + table_row(res.name, res.metrics) + "\n"
    write_text_atomic(out / "hitrate.md", table)
    metrics = dict(res.metrics)
    metrics["hypotheses_list"] = [h.summary() for h in res.predictor.hypotheses]
    write_text_atomic(out / "metrics.json", to_json(metrics, digits=6, indent=1))
    print(table, end="")
    t = res.metrics["timing"]
    print(f"prediction {t['predict_ms_per_scan']:.2f} ms/scan amortised ({t['predict_ms_per_call']:.1f} ms per call, "
          f"1 call per {args.every} scans)")
    for name, c in res.metrics.get("calibration", {}).items():      # learned_{free,occ}_precision
        what = {"free": "floor", "occ": "walls"}[name]
        est = f"{100 * c['estimated_precision']:.1f} % right on {c['observed_cells']} cells observed"
        if c["tau"] is None:
            print(f"calibration: the network's {what} was not {100 * c['target']:.0f} % right here ({est} at the "
                  f"validated threshold): none predicted at the end")
        else:
            print(f"calibration: the network's {what} at threshold {c['tau']:.2f}, {est}")
    share = res.metrics["area"].get("share_first_known_by_prediction")
    if res.run.world is None and res.metrics["config"]["method"] == "registration" and not (share or 0) >= 0.01:
        print("note: registration predicted under 1 % of this log's map (clutter and rough walls keep Ψ low); on "
              "real buildings the network's floor with gap walls does more: --predictor method=learned "
              "learned_walls=false gap_walls_m=2, and learned_free_precision=0.95 keeps its floor only where "
              "it has proven right in this building (docs/learned_predictor.md)")
    return 0


def _compare_specs(args) -> list[tuple[str, list[str], dict]]:
    """``(label, --predictor and the SPEC's KEY=VALUE items, their overrides)`` per ``--compare``
    SPEC (one unlabelled entry, ``--predictor`` alone, without it); each SPEC checked on its own (a
    CommandError naming it) and with ``--predictor``."""
    from pslam.agent.prediction.predictor import PredictorConfig
    from pslam.cli.common import CommandError, config_overrides, predictor_overrides

    if args.compare is None:
        return [("", args.predictor, predictor_overrides(args.predictor))]
    specs = []
    for spec in args.compare:
        items = [] if spec.strip() == "default" else [t.strip() for t in spec.split(",") if t.strip()]
        if spec.strip() != "default" and not items:
            raise CommandError(f"--compare {spec!r}: expected a comma list of KEY=VALUE or 'default'")
        config_overrides(PredictorConfig, items, "--compare", "predictor")
        specs.append((spec.strip(), args.predictor + items, predictor_overrides(args.predictor + items)))
    if len({label for label, _, _ in specs}) < len(specs):
        raise CommandError("--compare: each SPEC once")
    return specs


@writes_out("eval hitrate")
def run_eval_hitrate(args, run) -> int:
    """The hit-rate table of every source; with ``--compare`` one row per source and predictor
    (grouped by source) and ``metrics.json`` keyed by SPEC, then run name."""
    import argparse

    from pslam.eval.tables import pooled, table_header, table_row
    from pslam.experiments.commands import hitrate_runs
    from pslam.experiments.engine import make_executor

    sources = expand_sources(args.worlds)
    _eval_config(args, False)                     # bad options fail before any run
    specs = _compare_specs(args)
    options = {k: getattr(args, k) for k in ("every", "psi", "window", "include_walls", "phase", "route", "max_steps",
                                             "max_scans", "stride")}
    rows: dict[str, list[str]] = {}               # run name -> its rows, one per SPEC
    allm: dict = {}
    pooled_rows = []
    with make_executor(args.workers, args.ray) as executor:
        for label, items, overrides in specs:
            a = argparse.Namespace(**{**vars(args), "predictor": items})
            gen = []
            for src, name, metrics in hitrate_runs(sources, {**options, "predictor": overrides}, executor,
                                                   lambda s, a=a: _evaluate(s, a)):
                (allm.setdefault(label, {}) if label else allm)[name] = metrics
                rows.setdefault(name, []).append(table_row(f"{name} [{label}]" if label else name, metrics))
                if src.startswith("gen:"):
                    gen.append(metrics)
            if len(gen) > 1:
                what = f"generated offices pooled ({len(gen)})"
                pooled_rows.append(table_row(f"{what} [{label}]" if label else what, pooled(gen)))
    table = table_header() + "\n" + "\n".join([r for rs in rows.values() for r in rs] + pooled_rows) + "\n"
    print(table, end="")
    if run:
        write_outputs(run.staging, "table", table, "metrics", json_safe(allm, digits=6))
    return 0


@writes_out("eval threshold")
def run_eval_threshold(args, run) -> int:
    from pslam.cli.common import CommandError
    from pslam.eval.tables import pooled, table_header, table_row

    try:
        values = [float(v) for v in args.values.split(",") if v.strip()]
    except ValueError:
        raise CommandError(f"--values: expected comma-separated numbers, got {args.values!r}") from None
    sources = expand_sources(args.worlds)
    rows, allm = [], {}
    for v in values:
        ms = []
        for src in sources:
            res = _evaluate(src, args, psi=v)
            ms.append(res.metrics)
            allm.setdefault(str(v), {})[res.name] = res.metrics
        rows.append(table_row(f"Ψ ≥ {v:.2f}", pooled(ms)))
        print(rows[-1], flush=True)
    table = (f"pooled over {', '.join(sources)}\n\n" + table_header() + "\n" + "\n".join(rows) + "\n")
    print(table, end="")
    if run:
        write_outputs(run.staging, "threshold", table, "threshold", json_safe(allm, digits=6))
    return 0


@writes_out("eval exactness")
def run_eval_exactness(args, run) -> int:
    from tqdm import tqdm

    from pslam.cli.common import CommandError
    from pslam.eval.exactness import EXACTNESS_HEADER, exactness_pooled_row, exactness_row, exactness_study

    if args.targets < 1 or args.subcell < 1 or not args.rot_step > 0:
        raise CommandError("--targets and --subcell must be >= 1 and --rot-step > 0")
    rng = np.random.default_rng(args.seed)
    rot = np.arange(0.0, 360.0, args.rot_step)
    lines = list(EXACTNESS_HEADER)
    allr = {}
    all_rows = []
    for src in expand_sources(args.worlds):
        res = _evaluate(src, args, keep_snapshots=True)
        with tqdm(total=args.targets, desc=f"brute force {res.name}", unit="target", leave=False) as bar:
            try:
                ex = exactness_study(res, args.targets, rng, rot, args.subcell, progress=bar.update)
            except ValueError as e:
                print(f"{res.name}: {e}")
                continue
        allr[res.name] = ex
        all_rows += ex["rows"]
        lines.append(exactness_row(res.name, ex["summary"]))
        print(lines[-1], flush=True)
    if all_rows:
        lines.append(exactness_pooled_row(all_rows, _eval_config(args, False).predictor.psi_threshold))
    table = f"brute force: {len(rot)} rotations × every 1/{args.subcell}-cell translation\n\n" + "\n".join(lines) + "\n"
    print(table, end="")
    if run:
        write_outputs(run.staging, "exactness", table, "exactness", json_safe(allr, digits=6))
    return 0
