"""``pslam sweep SPEC.yaml``: a grid of experiment cells, resumable, on processes or Ray.

    pslam sweep SPEC.yaml [--out DIR] [--workers N | --ray local|auto|HOST:PORT]
                          [--only KEY ...] [--max-cells N] [--retry-errors] [--list]

The spec (:mod:`pslam.experiments.spec`; an example in ``examples/sweeps/``) names a task
(``hitrate``, ``explore``, ``filters``, ``evaluate``), its axes and an output folder. Every cell
streams into ``OUT/results.jsonl`` as it finishes; ``table.md`` and ``plot.png`` are written at
the end. Started again with the same spec, the sweep skips the cells already recorded; ``--only
KEY`` re-runs one cell alone (its key is in the table and the results file). Exit status 1 when
a cell of this session failed (recorded with its error; the others ran), 2 for a bad spec.
"""
from __future__ import annotations

from pslam.experiments.engine import add_executor_options


def register(sub) -> None:
    p = sub.add_parser("sweep", help="run a grid of experiment cells (resumable; processes or Ray)",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("spec", metavar="SPEC.yaml", help="the sweep spec")
    p.add_argument("--out", default=None, help="output folder (default: the spec's out)")
    add_executor_options(p)
    p.add_argument("--only", nargs="+", default=None, metavar="KEY",
                   help="run only these cells (keys or key prefixes), even if done")
    p.add_argument("--max-cells", type=int, default=None, help="stop after this many cells (resume later)")
    p.add_argument("--retry-errors", action="store_true", help="run the cells that failed before again")
    p.add_argument("--list", action="store_true", help="list the cells and their keys; run nothing")
    p.set_defaults(handler=run_sweep_cmd)


def run_sweep_cmd(args) -> int:
    from pslam.cli.common import CommandError
    from pslam.experiments.engine import make_executor
    from pslam.experiments.spec import load_spec
    from pslam.experiments.sweep import ResultsFile, run_sweep

    spec = load_spec(args.spec)                        # every spec error before anything runs
    if args.max_cells is not None and args.max_cells < 0:
        raise CommandError(f"--max-cells must be >= 0, got {args.max_cells}")
    if args.list:
        folder = args.out or spec.out
        latest = ResultsFile(f"{folder}/results.jsonl").latest() if folder else {}
        for c in spec.cells():
            status = latest[c.key]["status"] if c.key in latest else "todo"
            print(c.key, status, " ".join(f"{k}={v}" for k, v in c.point.items()))
        return 0
    with make_executor(args.workers, args.ray) as executor:
        s = run_sweep(spec, executor, out=args.out, only=args.only, max_cells=args.max_cells,
                      retry_errors=args.retry_errors)
    print(f"sweep {spec.task.name}: {s.cells} cells, {s.skipped} already done, {s.ran} run now "
          f"({s.errors} failed), {s.left} left; {s.seconds:.1f} s on {executor.name}; driver RSS "
          f"{s.rss_start_mb:.0f} → {s.rss_end_mb:.0f} MiB")
    plotted = (s.out / "plot.png").exists()
    why = "the spec has no axis to draw against" if spec.plot[0] is None else \
        f"no finished cell has a value of {spec.plot[1]!r} to draw"
    print(f"wrote {s.out}/: results.jsonl, table.md" + (", plot.png" if plotted else f" (no plot.png: {why})"))
    return 1 if s.errors else 0
