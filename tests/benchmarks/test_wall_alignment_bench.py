"""benchmarks/wall_alignment.py: how it scores predicted walls, and its argument errors."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

_path = Path(__file__).resolve().parents[2] / "benchmarks" / "wall_alignment.py"
_spec = importlib.util.spec_from_file_location("wall_alignment_bench", _path)
wa = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(wa)


def test_walls_scored_right_one_cell_off_or_wrong():
    final = np.zeros((10, 10), np.int8)
    final[5, :] = 1                                  # a wall along row 5
    final[0, 0] = -1                                 # never observed
    pred = np.full((10, 10), -1, np.int8)
    pred[5, 1] = pred[6, 2] = pred[8, 3] = 1         # right, one cell off, wrong
    pred[0, 0] = 1                                   # never observed: not scored
    pred[2, 2] = pred[5, 7] = 0                      # floor right, floor on the wall
    c = wa.classify(pred, final)
    assert c == {"walls": 3, "right": 1, "one_off": 1, "wrong": 1, "floor": 2, "floor_right": 1}
    img = wa.picture(pred, final, scale=2)
    assert img.shape == (20, 20, 3) and img.dtype == np.uint8
    assert tuple(img[2 * (9 - 8), 2 * 3]) == (230, 0, 0)      # row 8 drawn near the top (high y up)


def test_bad_seeds_are_refused():
    with pytest.raises(SystemExit, match="--seeds"):
        wa.main(["--seeds", "1-x"])
