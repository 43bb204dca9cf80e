"""``pslam evaluate``: a goal-selection policy against the frontier explorers, RBPF in the loop.

    pslam evaluate [POLICY.zip] [--worlds gen:0-19,office] [--seeds 0] [--particles 30] [--out DIR]

Runs the policy (default: the one shipped with pslam), the nearest-frontier and the
prediction-aware explorers on the same worlds and seeds with the real P-SLAM agent in the loop,
and writes ``table.md`` and ``results.json`` (:mod:`pslam.learning.evaluation`); with ``--run``
(a ``pslam train`` folder; default: the policy's own folder when it is one) also the run's
``learning_curve.png``. Generated offices ``gen:N`` with N < 1000 are never used in training.
"""
from __future__ import annotations

from pathlib import Path

from pslam.cli.common import add_overwrite_option, output_folder
from pslam.experiments.engine import add_executor_options, make_executor
from pslam.io.json_out import to_json


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="a trained exploration policy vs the frontier explorers",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("policy", nargs="?", default=None, metavar="POLICY.zip",
                   help="MaskablePPO policy (default: the shipped one); 'none' runs the explorers only")
    p.add_argument("--worlds", default="gen:0-19", help="comma list: gen:A-B, built-in names, world or ROS map "
                   "YAML files (default: gen:0-19)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="episode seeds (default: 0)")
    p.add_argument("--particles", type=int, default=30, help="RBPF particles in the loop (default: 30)")
    p.add_argument("--max-steps", type=int, default=4000, help="simulator steps per episode (default: 4000)")
    p.add_argument("--explorers", nargs="*", default=["frontier", "prediction-aware"],
                   help="baselines: frontier, prediction-aware, goal-0 (default: frontier prediction-aware)")
    add_executor_options(p)
    p.add_argument("--run", default=None, help="training run folder whose learning curve to draw")
    p.add_argument("--out", default="out/evaluate", help="output folder (default: out/evaluate)")
    add_overwrite_option(p)
    p.set_defaults(handler=run_evaluate)


def run_evaluate(args) -> int:
    from pslam.cli.common import CommandError, write_outputs
    from pslam.eval.sources import expand_sources

    try:
        from pslam.learning.curves import write_learning_curve
        from pslam.learning.evaluation import EvalSettings, evaluate, evaluation_table, shipped_policy_path
    except ImportError as e:
        raise CommandError(f"pslam evaluate needs the rl extra (pip install -e \".[rl]\"): {e}") from None
    if args.particles < 1 or args.max_steps < 1:
        raise CommandError("--particles and --max-steps must be >= 1")
    if args.policy == "none":
        policy = None
    elif args.policy is None:
        policy = shipped_policy_path()
        if policy is None:
            raise CommandError("no policy given and none shipped with this install; give POLICY.zip or 'none'")
    else:
        policy = Path(args.policy)
        if not policy.is_file():
            raise CommandError(f"{policy}: no such policy file")
    sources = expand_sources(args.worlds)
    settings = EvalSettings(particles=args.particles, max_sim_steps=args.max_steps)
    train_run = Path(args.run) if args.run else (policy.parent if policy is not None and
                                                 (Path(policy).parent / "monitor").is_dir() else None)
    with output_folder(args, "evaluate") as out:      # --out checked before the episodes
        with make_executor(args.workers, args.ray) as executor:
            results = evaluate(policy, sources, args.seeds, settings, explorers=args.explorers, executor=executor)
        header = (f"`pslam evaluate {args.policy or '(shipped policy)'} --worlds {args.worlds} --seeds "
                  f"{' '.join(map(str, args.seeds))} --particles {args.particles} --max-steps {args.max_steps}` "
                  f"(mean ± std over episodes; travel = true path length; {results['_meta']['seconds']:.0f} s)")
        table = header + "\n\n" + "\n".join(evaluation_table(results)) + "\n"
        print(table, end="")
        write_outputs(out.staging, "table", table, "results", results)
        if train_run is not None:
            write_learning_curve(train_run, out.staging / "learning_curve.png")
        print(to_json({"seconds": results["_meta"]["seconds"]}))
    return 0
