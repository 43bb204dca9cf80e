"""``pslam train-predictor``: train the learned structure predictor (a small U-Net, PyTorch on CPU).

    pslam train-predictor --out DIR [--seeds 1000-1199] [--epochs 6] [--occ-weight 12] [--seed 0]

Makes crops of generated offices of the ``--seeds`` (never 0-99, which the evaluation uses; the
last tenth of them is the validation split that chooses the confidence thresholds), partially
observed along simulated known-pose runs, trains for ``--epochs`` on one CPU thread and writes
``unet64.pt`` (weights + metadata) and ``training.json`` into ``DIR`` under the ``--out`` rule
(:mod:`pslam.cli.common`: nothing is in place until the run has finished)
(:mod:`pslam.learning.predictor_training`). Use the weights with ``--predictor method=learned
learned_weights=DIR/unet64.pt``; the shipped ones are ``pslam/agent/prediction/weights/unet64.pt``.
"""
from __future__ import annotations

import sys
import time

from pslam.cli.common import CommandError, add_overwrite_option, output_folder


def parse_seeds(text: str) -> list[int]:
    """``"1000-1023"`` or ``"1000,1003,1010-1012"`` → a list of seeds; CommandError if malformed."""
    from pslam.eval.sources import int_range

    out = []
    for part in (p.strip() for p in str(text).split(",")):
        if not part:
            continue
        try:
            out += int_range(part)
        except ValueError as e:
            raise CommandError(f"--seeds {part!r}: {e}; give A-B or a comma list of integers") from None
    if not out:
        raise CommandError("--seeds: no seed given")
    return out


def register(sub) -> None:
    p = sub.add_parser("train-predictor", help="train the learned structure predictor (U-Net, CPU)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out/train-predictor", help="output folder (default: out/train-predictor)")
    p.add_argument("--seeds", default="1000-1199", help="generated-office seeds, A-B or a comma list; not 0-99 "
                   "(default: 1000-1199, the shipped weights' recipe; the last tenth validates)")
    p.add_argument("--epochs", type=int, default=6, help="passes over the training crops (default: 6)")
    p.add_argument("--seed", type=int, default=0, help="seed of sampling, initialisation and batches (default: 0)")
    p.add_argument("--batch", type=int, default=32, help="crops per batch (default: 32)")
    p.add_argument("--lr", type=float, default=2e-3, help="peak Adam learning rate, one-cycle schedule (default: 2e-3)")
    p.add_argument("--snap-every", type=int, default=150, help="scans between map snapshots (default: 150)")
    p.add_argument("--per-snapshot", type=int, default=4, help="frontier crops per snapshot at most (default: 4)")
    p.add_argument("--max-sim-steps", type=int, default=8000, help="simulation steps per office at most "
                   "(default: 8000)")
    p.add_argument("--occ-weight", type=float, default=12.0, help="weight of the occupied class in the loss "
                   "(walls are rare among the unknown cells; default: 12)")
    add_overwrite_option(p)
    p.set_defaults(handler=run_train_predictor)


def run_train_predictor(args) -> int:
    if args.epochs < 1 or args.batch < 1 or args.snap_every < 1 or args.per_snapshot < 1 or not args.lr > 0 \
            or not args.occ_weight > 0:
        raise CommandError("--epochs, --batch, --snap-every and --per-snapshot must be >= 1, --lr and --occ-weight > 0")
    seeds = parse_seeds(args.seeds)
    try:
        from pslam.learning.predictor_training import train_predictor
    except ImportError as e:
        raise CommandError(f"{e}") from None
    t0 = time.perf_counter()
    with output_folder(args, "train-predictor") as run:
        s = train_predictor(run.staging, seeds, args.epochs, seed=args.seed, batch=args.batch, lr=args.lr,
                            snap_every=args.snap_every, per_snapshot=args.per_snapshot,
                            max_sim_steps=args.max_sim_steps, occ_weight=args.occ_weight)
    th = s["thresholds"]
    print(f"{s['train_crops']} training crops (seeds {s['train_seeds']}), {s['val_crops']} validation crops "
          f"(seeds {s['val_seeds']}), {s['parameters']} parameters, final loss {s['losses'][-1]:.4f}")
    nan = float("nan")
    print(f"thresholds: occupied τ={th['occ']['tau']:.2f} (validation precision "
          f"{th['occ'].get('precision', nan):.3f}), "
          f"free τ={th['free']['tau']:.2f} (validation precision {th['free'].get('precision', nan):.3f})")
    print(f"wall time {time.perf_counter() - t0:.0f} s (data {s['data_s']:.0f} s)")
    if not s["val_crops"]:
        print(f"pslam train-predictor: warning: no validation crops (seeds {s['val_seeds']}): the thresholds "
              "are not validated; give more --seeds or a larger --max-sim-steps", file=sys.stderr)
    return 0
