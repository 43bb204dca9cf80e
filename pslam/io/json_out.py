"""Strict JSON output: every JSON file or line pslam writes goes through :func:`to_json`.

JSON has no NaN or Infinity; Python's :mod:`json` writes them anyway (``NaN``, ``Infinity``), which
strict readers (``jq``, JavaScript, most other languages) reject. :func:`json_safe` turns them into
``null`` and :func:`to_json` then serialises with ``allow_nan=False``, so anything non-finite that
slips past :func:`json_safe` fails loudly here instead of producing an unreadable file.

A ``null`` metric means *undefined*, not zero: a rate with an empty denominator (no predicted
cell, no resolved hypothesis) or an error with nothing to average (no RPE pair on a trajectory
shorter than the pair spacing). Where a caller knows why, it writes the reason beside it (``pslam
score``: ``"rpe_null_reason"``).
"""
from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def json_safe(o: Any, digits: int | None = None) -> Any:
    """A copy of ``o`` in plain JSON types: NaN and ±inf become ``None``, numpy scalars and
    arrays Python numbers and lists, tuples lists, keys strings; floats rounded to ``digits``
    decimals when given."""
    if isinstance(o, dict):
        return {str(k): json_safe(v, digits) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v, digits) for v in o]
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (np.floating, float)):
        v = float(o)
        if not math.isfinite(v):
            return None
        return v if digits is None else round(v, digits)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.ndarray):
        return json_safe(o.tolist(), digits)
    return o


def to_json(o: Any, *, digits: int | None = None, **kwargs) -> str:
    """``json.dumps(json_safe(o, digits), allow_nan=False, **kwargs)``: strict JSON text.

    ``kwargs`` go to :func:`json.dumps` (``indent``, ``sort_keys``); raises ``ValueError`` if a
    non-finite float survives (it cannot, for the types :func:`json_safe` knows)."""
    return json.dumps(json_safe(o, digits), allow_nan=False, **kwargs)
