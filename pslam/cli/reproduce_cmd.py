"""``pslam reproduce office|l-corridor``: the P-SLAM paper's two experiments, end to end.

* ``office``: the P-SLAM agent (RBPF + structure prediction) explores the office from the marked
  start with the prediction-aware frontier explorer until no frontier is left; the wing behind the
  posts can only be glimpsed (the explorer looks through from viewpoints) and predicted, with
  chained prediction (``PredictorConfig.chain``: hypotheses extend hypotheses).
* ``l-corridor``: the Pioneer 3-DX experiment: the robot is driven along the corridor from A via
  B to C (the world's ``A_to_C`` route) while P-SLAM maps and predicts ahead, with corridor
  continuation (``PredictorConfig.corridor``, 6 m), which predicts the second leg before the corner.

Writes into ``--out``: ``map.png`` (final map, predictions in their own colour, like the paper's
figure), ``trajectory.png`` (true, estimated and dead-reckoned paths), ``trajectory_est.tum`` /
``trajectory_true.tum``, ``map.yaml``/``map.pgm`` (observed map), ``run.mp4`` (the run), and
``metrics.md`` / ``metrics.json``.
"""
from __future__ import annotations

from pslam.cli.common import add_overwrite_option, output_folder
from pslam.eval.reproduce import EXPERIMENTS


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="run the P-SLAM paper's experiments (office, l-corridor)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("experiment", choices=sorted(EXPERIMENTS), help="which experiment")
    p.add_argument("--out", default=None, help="output folder (default: out/reproduce-EXPERIMENT)")
    add_overwrite_option(p)
    p.add_argument("--particles", type=int, default=30, help="RBPF particles (default: 30)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    p.add_argument("--max-steps", type=int, default=None, help="step limit (default: the env's)")
    p.add_argument("--lidar-range", type=float, default=None, metavar="M",
                   help="lidar max range in m (default: the simulator's 80 m; e.g. 4 for a Hokuyo URG-04LX, "
                        "so that the corridor ahead is unseen and predicted)")
    p.add_argument("--predictor", nargs="+", default=[], metavar="KEY=VALUE",
                   help="PredictorConfig overrides on top of the experiment's, e.g. ends_fallback=true")
    p.add_argument("--video-every", type=int, default=3, metavar="K",
                   help="keep every K-th frame for run.mp4; 0 for no video (default: 3)")
    p.set_defaults(handler=run_reproduce)


def run_reproduce(args) -> int:
    from pslam.cli.common import CommandError, predictor_overrides
    from pslam.eval.reproduce import reproduce

    if args.particles < 1:
        raise CommandError(f"--particles must be >= 1, got {args.particles}")
    if args.max_steps is not None and args.max_steps < 1:
        raise CommandError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.video_every < 0:
        raise CommandError(f"--video-every must be >= 0, got {args.video_every}")
    args.out = args.out or f"out/reproduce-{args.experiment}"
    overrides = predictor_overrides(args.predictor)
    options = ("" if args.max_steps is None else f" --max-steps {args.max_steps}") + \
        ("" if args.lidar_range is None else f" --lidar-range {args.lidar_range:g}") + \
        ("" if not args.predictor else " --predictor " + " ".join(args.predictor))
    command = f"pslam reproduce {args.experiment} --particles {args.particles} --seed {args.seed}{options}"
    with output_folder(args, "reproduce") as run:     # --out checked before the experiment
        m = reproduce(args.experiment, run.staging, particles=args.particles, seed=args.seed,
                      max_steps=args.max_steps, lidar_range=args.lidar_range, predictor=overrides,
                      video_every=args.video_every, command=command)
        print("\n".join(m["table"]) + "\n")
    return 0
