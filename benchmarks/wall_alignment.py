#!/usr/bin/env python3
"""Registration's predicted walls with and without their alignment to observed wall lines.

    python benchmarks/wall_alignment.py [--seeds 100-119] [--png docs/wall_alignment_gen101.png --png-seed 101]

Maps each generated office (``gen:S``) with the true poses and predicts every 10 scans exactly as
``pslam eval hitrate`` does, once with the predictor's defaults and once with
``align_walls=false registration.snap_deg=0`` (the predictor before session 20), and prints per
office and pooled the predicted wall cells scored at first observation against the final map:
right, wrong but within one cell of a wall (a wall one cell off), wrong elsewhere, and the
predicted floor cells. The default seeds are the tuning split of session 20 (held out from it:
0-4, 20-29, 300-339). ``--png``: the final map of ``--png-seed`` for both predictors side by
side (observed walls black, floor white, unknown grey; predicted walls green where right, orange
one cell off, red wrong; predicted floor light green where right, magenta where a wall is).
"""
from __future__ import annotations

import argparse

import numpy as np

OFF = {"align_walls": False, "registration": {"snap_deg": 0.0}}


def _masks(first_pred: np.ndarray, final: np.ndarray) -> dict:
    """Bool rasters of the predictions scored at first observation against ``final``: walls right,
    one cell off a wall, wrong; floor right, floor on a wall."""
    import cv2

    scored = (first_pred >= 0) & (final >= 0)
    wall = final == 1
    near = cv2.dilate(wall.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    occ, free = scored & (first_pred == 1), scored & (first_pred == 0)
    return {"right": occ & wall, "one_off": occ & ~wall & near, "wrong": occ & ~near,
            "floor_right": free & ~wall, "floor_wall": free & wall}


def classify(first_pred: np.ndarray, final: np.ndarray) -> dict:
    """Counts of the predicted walls / floor scored at first observation against ``final``."""
    m = {k: int(v.sum()) for k, v in _masks(first_pred, final).items()}
    return {"walls": m["right"] + m["one_off"] + m["wrong"], "right": m["right"], "one_off": m["one_off"],
            "wrong": m["wrong"], "floor": m["floor_right"] + m["floor_wall"], "floor_right": m["floor_right"]}


#: colours of :func:`picture` (RGB), by :func:`_masks` key
COLOURS = {"floor_right": (200, 240, 200), "floor_wall": (230, 0, 230), "right": (0, 150, 0),
           "one_off": (255, 140, 0), "wrong": (230, 0, 0)}


def picture(first_pred: np.ndarray, final: np.ndarray, scale: int = 3) -> np.ndarray:
    """RGB image (rows top = high y) of the scored predictions on ``final`` (module docstring)."""
    img = np.full(final.shape + (3,), 128, np.uint8)
    img[final == 0] = 255
    img[final == 1] = 0
    for key, mask in _masks(first_pred, final).items():
        img[mask] = COLOURS[key]
    return np.kron(img[::-1], np.ones((scale, scale, 1), np.uint8))


def main(argv=None) -> int:
    from pslam.eval.hitrate import evaluate_run, hitrate_config
    from pslam.eval.sources import int_range, load_source
    from pslam.io.atomic import write_image_atomic

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="100-119", help="generator seeds, e.g. 100-119 or 5,7")
    ap.add_argument("--png", default=None, help="write the side-by-side picture of --png-seed here")
    ap.add_argument("--png-seed", type=int, default=101)
    args = ap.parse_args(argv)
    try:
        seeds = [s for part in args.seeds.split(",") for s in int_range(part)]
    except ValueError as e:
        raise SystemExit(f"--seeds {args.seeds!r}: {e}") from None
    total = {name: dict.fromkeys(("walls", "right", "one_off", "wrong", "floor", "floor_right"), 0)
             for name in ("aligned", "before")}
    print("| office | predictor | walls | right | one cell off | wrong | precision | floor cells | floor precision |")
    print("|---|---|---|---|---|---|---|---|---|")
    images = {}
    for s in seeds:
        run = load_source(f"gen:{s}")
        for name, over in (("aligned", {}), ("before", OFF)):
            res = evaluate_run(run, hitrate_config(predictor=over))
            c = classify(res.first_pred, res.final_tri)
            for k, v in c.items():
                total[name][k] += v
            print(_row(f"gen:{s}", name, c))
            if args.png and s == args.png_seed:
                images[name] = picture(res.first_pred, res.final_tri)
    for name, c in total.items():
        print(_row("pooled", name, c))
    if args.png:
        if len(images) != 2:
            raise SystemExit(f"--png-seed {args.png_seed} is not among --seeds {args.seeds}")
        gap = np.full((images["aligned"].shape[0], 12, 3), 255, np.uint8)
        both = np.concatenate([images["before"], gap, images["aligned"]], 1)
        write_image_atomic(args.png, both[:, :, ::-1])
        print(f"wrote {args.png} (left: before, right: aligned)")
    return 0


def _row(office: str, name: str, c: dict) -> str:
    p = c["right"] / c["walls"] if c["walls"] else float("nan")
    fp = c["floor_right"] / c["floor"] if c["floor"] else float("nan")
    return (f"| {office} | {name} | {c['walls']} | {c['right']} | {c['one_off']} | {c['wrong']} | {100 * p:.1f} % "
            f"| {c['floor']} | {100 * fp:.1f} % |")


if __name__ == "__main__":
    raise SystemExit(main())
