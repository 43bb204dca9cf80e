"""Checking environment config dicts: the one validation every env config goes through.

The ``PSlam/*`` environments (:mod:`pslam.sim.slam_env`) and the exploration and goal-selection
environments built on them (:mod:`pslam.tasks`) take nested ``config`` dicts over documented
defaults. :func:`merge_config` deep-merges a user's overrides into the defaults and checks every
value against its default, :func:`dataclass_from` does the same for a parameter dataclass
(``RobotParams``, ``LidarConfig``, ``PredictorConfig``, ...), and :func:`require_positive` checks
the options that must be > 0. Every error is a ``ValueError`` naming the option's path
(``config.explore.sim.noise: expected true or false, got 'no'``).

Rules, from the type of the default:

* a **section** (a dict default) takes a mapping; ``None``, a string or a list is an error naming
  the section (an empty ``{}`` keeps the defaults). Unknown keys of a non-empty section are errors.
* a **bool** takes only ``True`` / ``False``: a string such as ``'no'`` is truthy in Python, so it
  would silently turn the option *on*.
* an **int** takes an integer (not a bool, not ``2.5``), a **float** any finite real number: NaN
  or ±inf (a NaN penalty makes every reward NaN) are errors.
* a default that is ``None`` or a string takes anything here: its consumer checks it (a pose name
  or ``[x, y, heading]``, a mode name, ...). A dataclass field annotated ``... | None`` takes None.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import numbers
from collections.abc import Mapping


def check_option(default, value, where: str, optional: bool = False):
    """``value`` checked against the type of ``default`` (rules in the module docstring), as a
    plain Python value; ``ValueError`` naming ``where`` otherwise. ``optional``: None is accepted."""
    if value is None and optional:
        return None
    if isinstance(default, bool):
        if not isinstance(value, (bool, _np_bool())):
            raise ValueError(f"{where}: expected true or false, got {value!r}")
        return bool(value)
    if isinstance(default, numbers.Integral):
        if isinstance(value, (bool, _np_bool())) or not isinstance(value, numbers.Integral):
            raise ValueError(f"{where}: expected an integer, got {value!r}")
        return int(value)
    if isinstance(default, numbers.Real):
        if isinstance(value, (bool, _np_bool())) or not isinstance(value, numbers.Real):
            raise ValueError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ValueError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    return copy.deepcopy(value)


def _np_bool():
    import numpy as np
    return np.bool_


def merge_config(base: dict, override: Mapping | None, where: str = "config") -> dict:
    """Deep-merge ``override`` into a copy of ``base``, each value checked by :func:`check_option`
    against its default; ``ValueError`` naming the option for an unknown key, a section that is not
    a mapping or a value of the wrong type. ``override`` None: the defaults."""
    if override is None:
        override = {}
    if not isinstance(override, Mapping):
        raise ValueError(f"{where}: expected a mapping of options, got {type(override).__name__} {override!r}")
    out = copy.deepcopy(base)
    for key, value in override.items():
        path = f"{where}.{key}"
        if key not in base:
            raise ValueError(f"{path}: unknown option (known: {', '.join(sorted(map(str, base)))})")
        default = base[key]
        if isinstance(default, dict):
            if not isinstance(value, Mapping):
                raise ValueError(f"{path}: expected a mapping of options (a section), got "
                                 f"{type(value).__name__} {value!r}")
            out[key] = merge_config(default, value, path) if default else copy.deepcopy(dict(value))
        else:
            out[key] = check_option(default, value, path)
    return out


def dataclass_from(cls, overrides: Mapping | None, where: str):
    """``cls(**overrides)`` with each override checked by :func:`check_option` against the
    field's default (a mapping for a dataclass-valued field: that sub-config's overrides, checked
    the same way); unknown fields and the dataclass's own checks give a ``ValueError`` naming
    ``config.<where>.<field>``."""
    if overrides is None:
        overrides = {}
    if not isinstance(overrides, Mapping):
        raise ValueError(f"config.{where}: expected a mapping of options, got {type(overrides).__name__} {overrides!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    checked = {}
    for key, value in overrides.items():
        f = fields.get(key)
        if f is None:
            raise ValueError(f"config.{where}.{key}: unknown option (known: {', '.join(sorted(fields))})")
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = None
        if dataclasses.is_dataclass(default) and isinstance(value, Mapping):   # a sub-config section
            checked[key] = dataclass_from(type(default), value, f"{where}.{key}")
        else:
            checked[key] = check_option(default, value, f"config.{where}.{key}", optional="None" in str(f.type))
    try:
        return cls(**checked)
    except (TypeError, ValueError) as e:
        msg = str(e)
        raise ValueError(f"config.{msg}" if msg.startswith(f"{where}.") else f"config.{where}: {msg}") from None


def require_positive(config: Mapping, keys, where: str = "config", *, allow_zero: bool = False) -> None:
    """``ValueError`` naming the first of ``keys`` whose value is not > 0 (``>= 0`` with ``allow_zero``)."""
    for key in keys:
        v = config[key]
        if not (v >= 0 if allow_zero else v > 0):
            raise ValueError(f"{where}.{key}: must be {'>= 0' if allow_zero else '> 0'}, got {v!r}")
