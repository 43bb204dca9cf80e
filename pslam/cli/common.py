"""Helpers every ``pslam`` subcommand shares: the user-error exception, atomic output writing,
``--predictor KEY=VALUE`` parsing."""
from __future__ import annotations

import json
from pathlib import Path

from pslam.io.atomic import write_text_atomic


class CommandError(Exception):
    """Raised by a subcommand for a user error; printed as one line."""


def write_outputs(out, md_stem: str, table: str, json_stem: str, data) -> None:
    """Write ``table`` as ``out/<md_stem>.md`` beside ``out/<json_stem>.json`` (``data``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / f"{md_stem}.md", table)
    write_text_atomic(out / f"{json_stem}.json", json.dumps(data, indent=1))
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
