"""Regenerate the built-in world files, or write a random office world.

    python -m pslam.cli.regenerate_worlds --write-builtin [--dir DIR]
    python -m pslam.cli.regenerate_worlds --seed N [--out FILE.yaml|FILE.json]

The worlds themselves are built in :mod:`pslam.sim.world.builtin` and
:mod:`pslam.sim.world.office_generator`; this module only parses the options.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from pslam.sim.world.builtin import BUILTIN, write_builtin
from pslam.sim.world.loading import WORLDS_DIR
from pslam.sim.world.office_generator import generate_office
from pslam.sim.world.writer import world_header, write_world

PROG = "python -m pslam.cli.regenerate_worlds"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog=PROG, description="Write the built-in worlds or a random office world.")
    ap.add_argument("--write-builtin", action="store_true",
                    help=f"regenerate {', '.join(BUILTIN)} in {WORLDS_DIR} (or --dir)")
    ap.add_argument("--dir", type=Path, default=WORLDS_DIR, help="output folder of --write-builtin")
    ap.add_argument("--seed", type=int, help="seed of a random office")
    ap.add_argument("--out", type=Path, help="output file (.yaml or .json) of the random office")
    args = ap.parse_args(argv)
    if not args.write_builtin and args.seed is None:
        ap.error("nothing to do: give --write-builtin and/or --seed N --out FILE")
    if args.out is not None and args.seed is None:
        ap.error("--out needs --seed N")
    if args.write_builtin:
        for path in write_builtin(args.dir):
            print(f"wrote {path}")
    if args.seed is not None:
        out = args.out or Path(f"office_seed{args.seed}.yaml")
        world = generate_office(args.seed)
        write_world(world, out, world_header(world, f"{PROG} --seed {args.seed}"))
        print(f"wrote {out} ({len(world.segments())} segments)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
