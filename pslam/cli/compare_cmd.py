"""``pslam compare explorers|filters``: experiments that compare agents.

``explorers``: plain vs prediction-aware frontier exploration over worlds and seeds.

Each episode runs in the exploration environment with the P-SLAM agent inside (30 particles by
default) and no termination at the coverage goal, until the explorer has no frontier left or the
step limit. Metrics per episode (:meth:`pslam.eval.episodes.EpisodeResult.metrics`): travel (true
path length, m) and steps to 85 % / 90 % of the reachable floor covered by the combined map
(observed ∪ predicted), *correctly* covered by it (its state agrees with the ground truth, so a
wrong prediction does not count), and covered by the observed map alone; final coverage, ATE,
hit rates. The table
gives mean ± std over episodes and the travel saving of the prediction-aware explorer (only where
every episode of both explorers reached the level).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from pslam.cli.common import predictor_overrides, write_outputs


def register(sub) -> None:
    p = sub.add_parser("compare", help="experiments that compare agents (explorers)",
                       description=__doc__.split("\n\n")[0])
    what = p.add_subparsers(dest="what", metavar="WHAT")
    what.required = True
    e = what.add_parser("explorers", help="plain vs prediction-aware frontier exploration",
                        description=__doc__.split("\n\n")[1])
    e.add_argument("--worlds", nargs="+", default=["office", "random"],
                   help="world names; 'random' means generated offices, one per seed (default: office random)")
    e.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="episode seeds (default: 0 1 2)")
    e.add_argument("--particles", type=int, default=30)
    e.add_argument("--max-steps", type=int, default=4000)
    e.add_argument("--psi-trust", type=float, default=0.8,
                   help="active hypotheses with Ψ at least this are trusted by the prediction-aware explorer")
    e.add_argument("--psi-trust-chained", type=float, default=None,
                   help="Ψ a chained hypothesis needs to be trusted before it is confirmed (default: --psi-trust; "
                        "inf: never)")
    e.add_argument("--predict-every", type=int, default=None,
                   help="steps between predictor calls (default: the env's, 10)")
    e.add_argument("--predictor", nargs="+", default=[], metavar="KEY=VALUE",
                   help="PredictorConfig overrides, e.g. chain=true max_targets=6 (default: the env's)")
    e.add_argument("--out", default="out/compare-explorers", help="folder for results.json and table.md")
    e.set_defaults(handler=run_compare_explorers)
    f = what.add_parser("filters", help="P-SLAM (S2 on) vs plain RBPF (S2 off) along a scripted route",
                        description="Pose error (ATE) and map accuracy of P-SLAM (hypotheses in the particle "
                                    "weights) vs plain RBPF (S2 weight 0, same seed and sensor stream) along each "
                                    "world's 'tour' route, at several particle counts.")
    f.add_argument("--worlds", nargs="+", default=["office", "random"],
                   help="world names; 'random' means a generated office per seed (default: office random)")
    f.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    f.add_argument("--particles", type=int, nargs="+", default=[5, 10, 30])
    f.add_argument("--max-steps", type=int, default=1500, help="steps of the route to drive (default: 1500)")
    f.add_argument("--out", default="out/compare-filters")
    f.set_defaults(handler=run_compare_filters)


def _write(out: Path, header: str, md: list[str], results) -> int:
    """Write ``table.md`` and ``results.json`` into ``out`` and print the table."""
    table = header + "\n\n" + "\n".join(md) + "\n"
    print(table, end="")
    write_outputs(out, "table", table, "results", results)
    return 0


def _fmt(stat: dict, digits: int = 1) -> str:
    if stat["mean"] is None:
        return "n/a"
    s = f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"
    return s + (f" ({stat['missing']} never)" if stat["missing"] else "")


def run_compare_explorers(args) -> int:
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)
    from pslam.cli.common import CommandError
    from pslam.eval.episodes import run_exploration, summarize

    overrides = predictor_overrides(args.predictor)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    rows = []
    for world in args.worlds:
        env_id = "PSlam/RandomOffice-Explore-v0" if world == "random" else "PSlam/Office-Explore-v0"
        kwargs = {} if world == "random" else {"world": world}
        per = {}
        for explorer in ("frontier", "prediction-aware"):
            eps = []
            for seed in args.seeds:
                try:
                    config = {"particles": args.particles, "coverage_goal": 1.0}
                    if args.predict_every:
                        config["predict_every"] = args.predict_every
                    if overrides:
                        config["predictor"] = overrides
                    env = gym.make(env_id, config=config, max_episode_steps=args.max_steps, **kwargs)
                except FileNotFoundError as e:
                    raise CommandError(str(e)) from None
                eps.append(run_exploration(env, explorer, seed=seed, psi_trust=args.psi_trust, progress=True,
                                           psi_trust_chained=args.psi_trust_chained))
                env.close()
            per[explorer] = eps
        results[world] = {k: [r.metrics() for r in v] for k, v in per.items()}
        kinds = ("combined", "correct", "observed")
        travel_keys = [f"travel_to_{lv}_{kind}_m" for lv in ("85", "90") for kind in kinds]
        keys = travel_keys + ["final_coverage", "final_coverage_correct", "ate_m", "first_prediction_hit_rate",
                              "hypothesis_hit_rate"]
        s = {k: summarize(v, keys) for k, v in per.items()}
        for level in ("85", "90"):
            for kind in kinds:
                key = f"travel_to_{level}_{kind}_m"
                f, p = s["frontier"][key], s["prediction-aware"][key]
                saving = None           # only over the same episodes: a level never reached has no travel
                if f["mean"] and p["mean"] is not None and not (f["missing"] or p["missing"]):
                    saving = 1.0 - p["mean"] / f["mean"]
                rows.append((world, f"travel to {level} % ({kind})", _fmt(f), _fmt(p),
                             f"{saving:+.1%}" if saving is not None else
                             "n/a (not every episode got there)" if f["missing"] or p["missing"] else "n/a"))
        for key, label, d in (("final_coverage", "final coverage (combined)", 3),
                              ("final_coverage_correct", "final coverage (correct)", 3), ("ate_m", "ATE (m)", 3),
                              ("first_prediction_hit_rate", "first-prediction hit rate", 3),
                              ("hypothesis_hit_rate", "hypothesis hit rate", 3)):
            rows.append((world, label, _fmt(s["frontier"][key], d), _fmt(s["prediction-aware"][key], d), ""))
    md = ["| world | metric | frontier | prediction-aware | saving |", "|---|---|---|---|---|"]
    md += [f"| {' | '.join(r)} |" for r in rows]
    header = (f"`pslam compare explorers --worlds {' '.join(args.worlds)} --seeds {' '.join(map(str, args.seeds))} "
              f"--psi-trust {args.psi_trust} " +
              (f"--psi-trust-chained {args.psi_trust_chained} " if args.psi_trust_chained is not None else "") +
              (f"--predict-every {args.predict_every} " if args.predict_every else "") +
              (f"--predictor {' '.join(args.predictor)} " if args.predictor else "") +
              f"--particles {args.particles}` (mean ± std over seeds; saving = 1 − aware / plain)")
    return _write(out, header, md, results)


def _map_iou(base) -> float:
    """Occupied-cell IoU (1-cell tolerance) of the agent's observed map vs the true walls,
    over the cells it observed."""
    from pslam.eval.metrics import map_scores

    observed, _, spec = base.agent.combined()
    region = observed >= 0
    return map_scores(observed == 1, spec, base.truth == 1, spec, tolerance_cells=1, region=region).iou


def run_compare_filters(args) -> int:
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)
    from pslam.eval.episodes import run_exploration

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, results = [], []
    for world in args.worlds:
        env_id = "PSlam/RandomOffice-Explore-v0" if world == "random" else "PSlam/Office-Explore-v0"
        kwargs = {} if world == "random" else {"world": world}
        for n in args.particles:
            stats = {}
            for name, weight in (("rbpf", 0.0), ("pslam", 1.0)):
                ates, ious = [], []
                for seed in args.seeds:
                    env = gym.make(env_id, config={"particles": n, "s2_weight": weight, "coverage_goal": 1.0},
                                   max_episode_steps=args.max_steps, **kwargs)
                    res = run_exploration(env, "route", seed=seed, max_steps=args.max_steps, progress=True,
                                          route="tour")
                    m = res.metrics()
                    iou = _map_iou(env.unwrapped)
                    results.append({"world": world, "particles": n, "filter": name, "seed": seed,
                                    "ate_m": m["ate_m"], "map_iou": round(iou, 4), "steps": m["steps"],
                                    "hypotheses": m["hypotheses"]})
                    ates.append(m["ate_m"])
                    ious.append(iou)
                    env.close()
                stats[name] = (np.mean(ates), np.std(ates), np.mean(ious), np.std(ious))
            r, p = stats["rbpf"], stats["pslam"]
            rows.append((world, str(n), f"{r[0]:.3f} ± {r[1]:.3f}", f"{p[0]:.3f} ± {p[1]:.3f}",
                         f"{r[2]:.3f} ± {r[3]:.3f}", f"{p[2]:.3f} ± {p[3]:.3f}"))
    md = ["| world | particles | ATE RBPF (m) | ATE P-SLAM (m) | map IoU RBPF | map IoU P-SLAM |",
          "|---|---|---|---|---|---|"] + [f"| {' | '.join(r)} |" for r in rows]
    header = (f"`pslam compare filters --worlds {' '.join(args.worlds)} --seeds {' '.join(map(str, args.seeds))} "
              f"--particles {' '.join(map(str, args.particles))} --max-steps {args.max_steps}` "
              f"(mean ± std over seeds; IoU of occupied cells, 1-cell tolerance, over observed cells)")
    return _write(out, header, md, results)
