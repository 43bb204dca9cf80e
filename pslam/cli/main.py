"""The ``pslam`` command line: one subcommand per job.

    pslam reproduce office|l-corridor  the P-SLAM paper's experiments, end to end
    pslam slam LOG_OR_WORLD ...        RBPF SLAM on a CARMEN log or a simulated run
    pslam score EST REF.tum            ATE / RPE of a trajectory or a log's odometry
    pslam predict WORLD_OR_LOG ...     structure prediction and its hit rates
    pslam eval hitrate|threshold|exactness   prediction tables
    pslam compare explorers|filters    frontier vs prediction-aware; P-SLAM vs RBPF
    pslam sweep SPEC.yaml              a grid of cells (worlds × seeds × ...), resumable; processes or Ray
    pslam drive WORLD --out DIR        drive the robot with a scripted driver, save frames/video
    pslam worlds                       list the built-in worlds

Bad input (a malformed world or log, a bad option, a size that does not fit in memory) ends with one
``pslam: error: ...`` line and exit status 2, never a traceback: every input error is a ``ValueError``
subclass (``WorldFileError``, ``MapFileError``, ``CarmenFormatError``, ``TumFormatError``, ...) or an
``OSError`` naming the file, line or field. Recoverable problems in a stream (malformed or
out-of-order log lines, invalid beams, odometry jumps) are one counted warning each, and the rest is
processed.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from pslam.cli.common import CommandError

#: Modules that contribute subcommands through ``register(subparsers)``.
SUBCOMMAND_MODULES = ("pslam.cli.drive_cmd", "pslam.cli.slam_cmd", "pslam.cli.predict_cmd", "pslam.cli.reproduce_cmd",
                      "pslam.cli.compare_cmd", "pslam.cli.score_cmd", "pslam.cli.train_cmd", "pslam.cli.evaluate_cmd",
                      "pslam.cli.train_predictor_cmd", "pslam.cli.sweep_cmd")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pslam", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:      # a subcommand not built yet
                continue
            raise
        module.register(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one ``pslam: warning: ...`` line each (the message names the file and line),
    without Python's source-line echo."""
    print(f"pslam: warning: {message}", file=sys.stderr if file is None else file)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from gymnasium.error import Error as GymError

    from pslam.io.rosmap import MapFileError
    from pslam.sim.world.world import WorldFileError

    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            return int(args.handler(args) or 0)
    except (CommandError, WorldFileError, MapFileError, OSError, ValueError, GymError) as e:
        print(f"pslam: error: {e}", file=sys.stderr)
        return 2
    except MemoryError as e:  # the last line of defence: sizes are checked up front where they can be
        print(f"pslam: error: out of memory{': ' + str(e) if str(e) else ''} (fewer particles, a coarser "
              f"--resolution or a smaller world need less)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pslam: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
