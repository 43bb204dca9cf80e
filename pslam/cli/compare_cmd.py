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

from pslam.cli.common import add_overwrite_option, predictor_overrides, write_outputs, writes_out
from pslam.experiments.engine import add_executor_options, make_executor


def register(sub) -> None:
    p = sub.add_parser("compare", help="frontier vs prediction-aware explorers; P-SLAM vs plain RBPF",
                       description=__doc__.split("\n\n")[0])
    what = p.add_subparsers(dest="what", metavar="WHAT")
    what.required = True
    e = what.add_parser("explorers", help="plain vs prediction-aware frontier exploration",
                        description=__doc__.split("\n\n")[1])
    e.add_argument("--worlds", nargs="+", default=["office", "random"],
                   help="world names, space- or comma-separated; 'random' means generated offices, one per "
                        "seed (default: office random)")
    e.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="episode seeds (default: 0 1 2)")
    e.add_argument("--particles", type=int, default=30, help="RBPF particles (default: 30)")
    e.add_argument("--max-steps", type=int, default=4000, help="step limit of each episode (default: 4000)")
    e.add_argument("--psi-trust", type=float, default=0.8,
                   help="active hypotheses with Ψ at least this are trusted by the prediction-aware explorer")
    e.add_argument("--psi-trust-chained", type=float, default=None,
                   help="Ψ a chained hypothesis needs to be trusted before it is confirmed (default: --psi-trust; "
                        "inf: never)")
    e.add_argument("--predict-every", type=int, default=None,
                   help="steps between predictor calls (default: the env's, 10)")
    e.add_argument("--predictor", nargs="+", default=[], metavar="KEY=VALUE",
                   help="PredictorConfig overrides, e.g. chain=true max_targets=6 (default: the env's)")
    e.add_argument("--out", default="out/compare-explorers",
                   help="folder for results.json and table.md (default: out/compare-explorers)")
    add_overwrite_option(e)
    add_executor_options(e)
    e.set_defaults(handler=run_compare_explorers)
    f = what.add_parser("filters", help="P-SLAM (S2 on) vs plain RBPF (S2 off) along a scripted route",
                        description="Pose error (ATE) and map accuracy of P-SLAM (hypotheses in the particle "
                                    "weights) vs plain RBPF (S2 weight 0, same seed and sensor stream) along each "
                                    "world's 'tour' route (else its first), at several particle counts.")
    f.add_argument("--worlds", nargs="+", default=["office", "random"],
                   help="world names, space- or comma-separated; 'random' means a generated office per seed "
                        "(default: office random)")
    f.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="episode seeds (default: 0 1)")
    f.add_argument("--particles", type=int, nargs="+", default=[5, 10, 30],
                   help="particle counts to compare (default: 5 10 30)")
    f.add_argument("--max-steps", type=int, default=1500, help="steps of the route to drive (default: 1500)")
    f.add_argument("--proposal", choices=("improved", "motion"), default="improved",
                   help="the RBPF's proposal: improved (scan matching, GMapping; default) or motion (the odometry "
                        "motion model alone, FastSLAM 1, as the paper's RBPF)")
    f.add_argument("--out", default="out/compare-filters",
                   help="folder for results.json and table.md (default: out/compare-filters)")
    add_overwrite_option(f)
    add_executor_options(f)
    f.set_defaults(handler=run_compare_filters)


def _world_list(items: list[str]) -> list[str]:
    """``--worlds`` as space- or comma-separated names (``office random`` or ``office,random``, as
    ``pslam eval`` takes them)."""
    return [w for item in items for w in item.split(",") if w]


def _write(out: Path, header: str, md: list[str], results) -> int:
    """Write ``table.md`` and ``results.json`` into ``out`` and print the table."""
    table = header + "\n\n" + "\n".join(md) + "\n"
    print(table, end="")
    write_outputs(out, "table", table, "results", results)
    return 0


@writes_out("compare explorers")                  # --out checked before the episodes
def run_compare_explorers(args, run) -> int:
    from pslam.eval.comparison import compare_explorers

    args.worlds = _world_list(args.worlds)
    with make_executor(args.workers, args.ray) as executor:
        md, results = compare_explorers(args.worlds, args.seeds, particles=args.particles, max_steps=args.max_steps,
                                        psi_trust=args.psi_trust, psi_trust_chained=args.psi_trust_chained,
                                        predict_every=args.predict_every,
                                        predictor=predictor_overrides(args.predictor), executor=executor)
    header = (f"`pslam compare explorers --worlds {' '.join(args.worlds)} --seeds {' '.join(map(str, args.seeds))} "
              f"--psi-trust {args.psi_trust} " +
              (f"--psi-trust-chained {args.psi_trust_chained} " if args.psi_trust_chained is not None else "") +
              (f"--predict-every {args.predict_every} " if args.predict_every else "") +
              (f"--predictor {' '.join(args.predictor)} " if args.predictor else "") +
              f"--particles {args.particles} --max-steps {args.max_steps}` "
              f"(mean ± std over seeds; saving = 1 − aware / plain)")
    return _write(run.staging, header, md, results)


@writes_out("compare filters")
def run_compare_filters(args, run) -> int:
    from pslam.eval.comparison import compare_filters

    args.worlds = _world_list(args.worlds)
    with make_executor(args.workers, args.ray) as executor:
        md, results = compare_filters(args.worlds, args.seeds, args.particles, args.max_steps, executor=executor,
                                      proposal=args.proposal)
    header = (f"`pslam compare filters --worlds {' '.join(args.worlds)} --seeds {' '.join(map(str, args.seeds))} "
              f"--particles {' '.join(map(str, args.particles))} --max-steps {args.max_steps} "
              f"--proposal {args.proposal}` "
              f"(mean ± std over seeds; IoU of occupied cells, 1-cell tolerance, over observed cells)")
    return _write(run.staging, header, md, results)
