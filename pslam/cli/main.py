"""The ``pslam`` command line: one subcommand per job.

    pslam reproduce office|l-corridor  the P-SLAM paper's experiments, end to end
    pslam slam LOG_OR_WORLD ...        RBPF SLAM on a CARMEN log or a simulated run
    pslam score EST REF.tum            ATE / RPE of a trajectory or a log's odometry
    pslam predict WORLD_OR_LOG ...     structure prediction and its hit rates
    pslam eval hitrate|threshold|exactness   prediction tables
    pslam compare explorers|filters    frontier vs prediction-aware; P-SLAM vs RBPF
    pslam drive WORLD --out DIR        drive the robot with a scripted driver, save frames/video
    pslam worlds                       list the built-in worlds

Bad input (a malformed world or log, a bad option) ends with one ``pslam: error: ...`` line and
exit status 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

#: Modules that contribute subcommands through ``register(subparsers)``.
SUBCOMMAND_MODULES = ("pslam.cli.drive_cmd", "pslam.cli.slam_cmd", "pslam.cli.predict_cmd", "pslam.cli.reproduce_cmd",
                      "pslam.cli.compare_cmd", "pslam.cli.score_cmd")


class CommandError(Exception):
    """Raised by a subcommand for a user error; printed as one line."""


def write_outputs(out, md_stem: str, table: str, json_stem: str, data) -> None:
    """Write ``table`` as ``out/<md_stem>.md`` beside ``out/<json_stem>.json`` (``data``)."""
    import json
    from pathlib import Path

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{md_stem}.md").write_text(table)
    (out / f"{json_stem}.json").write_text(json.dumps(data, indent=1))
    print(f"wrote {out / (md_stem + '.md')}, {out / (json_stem + '.json')}")


def predictor_overrides(items: list[str]) -> dict:
    """``["chain=true", "max_targets=6"]`` → ``{"chain": True, "max_targets": 6}``, checked
    against :class:`~pslam.agent.prediction.predictor.PredictorConfig`."""
    from dataclasses import fields

    from pslam.agent.prediction.predictor import PredictorConfig

    known = {f.name: f for f in fields(PredictorConfig)}
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or key not in known:
            scalar = sorted(k for k, f in known.items() if f.type in ("bool", "int", "float", "str"))
            raise CommandError(f"--predictor {item!r}: expected KEY=VALUE with KEY one of {', '.join(scalar)}")
        kind = known[key].type
        try:
            if kind == "bool":
                if text.lower() not in ("true", "false", "on", "off", "1", "0"):
                    raise ValueError(text)
                out[key] = text.lower() in ("true", "on", "1")
            elif kind in ("int", "float", "str"):
                out[key] = {"int": int, "float": float, "str": str}[kind](text)
            else:
                raise CommandError(f"--predictor {key}: only scalar fields can be set here")
        except ValueError:
            raise CommandError(f"--predictor {item!r}: {text!r} is not a valid {kind}") from None
    try:
        PredictorConfig(**out)
    except (TypeError, ValueError) as e:
        raise CommandError(f"--predictor: {e}") from None
    return out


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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from gymnasium.error import Error as GymError

    from pslam.io.rosmap import MapFileError
    from pslam.sim.world.world import WorldFileError

    try:
        return int(args.handler(args) or 0)
    except (CommandError, WorldFileError, MapFileError, OSError, ValueError, GymError) as e:
        print(f"pslam: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("pslam: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
