"""``pslam score``: ATE / RPE of any trajectory against a reference, as the data sets' README scores.

    pslam score EST REF.tum [--delta 1.0] [--max-dt 0.02]

``EST`` is a TUM trajectory (from ``pslam slam``, GMapping, Cartographer, ...) or a CARMEN log, whose
laser odometry (dead reckoning) is scored; ``REF`` a TUM trajectory or a data-set name (``intel``:
the data set's ``intel-ref.tum``). Poses are associated by nearest timestamp within
``--max-dt`` s (out-of-order poses dropped), or by order where a log has no usable time stamps (one
constant value, a clock running backwards; a note says so); ATE = position RMSE without alignment (both
must start in the same frame), aligned ATE = the same after the best rigid 2-D alignment (Umeyama
without scale, as evo's ``--align``); RPE = mean relative-pose error over each pose and the first later one
``--delta`` m of reference path away (translation m, rotation deg); see :mod:`pslam.eval.metrics`.
Prints one JSON line (strict JSON: an undefined RPE, when the associated reference poses span less
than ``--delta`` m, is ``null`` with ``rpe_null_reason`` beside it and a note on stderr).
"""
from __future__ import annotations

import sys
from pathlib import Path

from pslam.io.json_out import to_json


def register(sub) -> None:
    p = sub.add_parser("score", help="ATE (unaligned, aligned) / RPE of a trajectory (TUM) or a log's odometry",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("estimate", metavar="EST", help="TUM trajectory, or a CARMEN log (scores its odometry)")
    p.add_argument("reference", metavar="REF.tum", help="reference trajectory (TUM), or a data-set name "
                                                         "(intel, edmonton, ...) for its NAME-ref.tum")
    p.add_argument("--delta", type=float, default=1.0, help="RPE pair spacing, m of reference path (default: 1)")
    p.add_argument("--max-dt", type=float, default=0.02, help="timestamp association tolerance, s (default: 0.02)")
    p.set_defaults(handler=run_score)


def run_score(args) -> int:
    from pslam.cli.common import CommandError
    from pslam.eval.metrics import trajectory_scores
    from pslam.io.tum import read_tum

    if not args.delta > 0:
        raise CommandError(f"--delta must be > 0, got {args.delta}")
    if not args.max_dt > 0:
        raise CommandError(f"--max-dt must be > 0, got {args.max_dt}")
    if not Path(args.reference).exists():          # a data-set name: its reference trajectory
        from pslam.io.datasets import DATASET_NAMES, find_dataset
        if args.reference in DATASET_NAMES:
            args.reference = str(find_dataset(f"{args.reference}-ref.tum"))
    for f in (args.estimate, args.reference):
        if not Path(f).is_file():
            raise CommandError(f"{f}: {'is a folder, not a file' if Path(f).is_dir() else 'no such file'}")
    ref = read_tum(args.reference)
    name = args.estimate
    if name.endswith(".tum") or name.endswith(".txt"):
        est = read_tum(name)
        t, poses, kind = est.timestamps, est.poses, "trajectory"
    else:
        from pslam.io.carmen import read_carmen
        log = read_carmen(name)
        t, poses, kind = log.scan_timestamps(), log.scan_odometry(), "log odometry"
    from pslam.eval.slam_report import require_matching_reference
    how = require_matching_reference(t, ref.timestamps, name, args.reference, args.max_dt)
    s = trajectory_scores(t, poses, ref.timestamps, ref.poses, delta=args.delta, max_dt=args.max_dt, matching=how)
    out = {"estimate": name, "kind": kind, "reference": args.reference, **s.as_dict()}
    if s.rpe_pairs == 0:  # RPE undefined, not zero: printed as null with the reason (exit status 0: ATE stands)
        out["rpe_null_reason"] = (f"no RPE pair: the {s.pairs} associated reference poses span less than "
                                  f"--delta {args.delta:g} m of path")
        print(f"pslam score: note: {out['rpe_null_reason']}", file=sys.stderr)
    print(to_json(out, digits=4))
    return 0
