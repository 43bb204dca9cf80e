"""Helpers every ``pslam`` subcommand shares: the user-error exception, the ``--out`` folder
rule, table + JSON output, ``--predictor KEY=VALUE`` parsing.

The ``--out`` rule (every command that writes a folder: ``slam``, ``drive``, ``predict``,
``eval hitrate|threshold|exactness --out``, ``reproduce``, ``compare``, ``evaluate``), checked
before any work by :func:`output_folder` (:class:`pslam.io.run_folder.RunFolder`):

* a new or empty folder is used; a path that is a file, or a folder that cannot be created or
  written, is refused;
* a non-empty folder is refused unless it holds a previous pslam run's complete
  ``manifest.json`` *and* ``--overwrite`` is given; then the files that manifest lists are
  deleted when the new run has finished, just before its files are moved in. A file the manifest
  does not list is never deleted: ``--overwrite`` refuses, naming it;
* the run writes into a hidden staging folder inside ``--out``; at the end its files are renamed
  into place and ``manifest.json`` (command, arguments, every file with its size, ``"complete":
  true``) is written last. An error or Ctrl-C before that leaves the folder as it was (the
  previous run intact, or no folder), never a half-written file or a mix of two runs.

``pslam train`` keeps its run folder (checkpoints, ``--resume``): the same checks, but a
non-empty folder is accepted only when it is a training run (``config.json``; ``train`` itself
refuses another run's config, or a run without ``--resume``) and there is no ``--overwrite``; its
manifest is removed when a session starts and written, listing every file of the folder, when it
ends.
"""
from __future__ import annotations

import functools
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pslam.io.atomic import write_text_atomic
from pslam.io.json_out import to_json
from pslam.io.run_folder import OutputFolderError, RunFolder


class CommandError(Exception):
    """Raised by a subcommand for a user error; printed as one line."""


def add_overwrite_option(parser) -> None:
    """Add ``--overwrite`` (replace a previous run's files in ``--out``) to ``parser``."""
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the files of a previous pslam run in --out (only those its manifest.json "
                             "lists; any other file there makes the command refuse)")


@contextmanager
def output_folder(args, command: str, *, in_place_marker: str | None = None,
                  check=None) -> Iterator[RunFolder | None]:
    """The ``--out`` folder of a command under the rule above, as a context manager.

    Entering checks ``args.out`` (a :class:`CommandError` before any work); the body writes into
    ``run.staging``; a normal exit moves the files into place, writes ``manifest.json`` and prints
    one ``wrote DIR/: ...`` line; an exception or Ctrl-C leaves the folder as it was. Yields
    ``None`` when ``args.out`` is ``None`` (an optional ``--out`` not given). ``in_place_marker``,
    ``check``: as in :class:`~pslam.io.run_folder.RunFolder`."""
    if getattr(args, "out", None) is None:
        yield None
        return
    arguments = {k: v for k, v in vars(args).items() if not callable(v)}
    run = RunFolder(args.out, command, arguments, overwrite=bool(getattr(args, "overwrite", False)),
                    in_place_marker=in_place_marker, label=f"--out {args.out}", check=check)
    try:
        run.prepare()
    except OutputFolderError as e:
        raise CommandError(str(e)) from None
    with run:                                       # commit on success, abort on an error / Ctrl-C
        yield run
    names = [f.relative_to(run.path).as_posix() for f in run.files]
    print(f"wrote {run.path}/: " + ", ".join(names[:12]) + (f" and {len(names) - 12} more" if len(names) > 12 else ""))


def writes_out(command: str):
    """Decorate a handler ``handler(args, run)`` so that it runs inside :func:`output_folder`
    (``run``: the :class:`~pslam.io.run_folder.RunFolder`, ``None`` without ``--out``)."""
    def decorate(handler):
        @functools.wraps(handler)
        def wrapped(args):
            with output_folder(args, command) as run:
                return handler(args, run)
        return wrapped
    return decorate


def write_outputs(out, md_stem: str, table: str, json_stem: str, data) -> None:
    """Write ``table`` as ``out/<md_stem>.md`` beside ``out/<json_stem>.json`` (``data``), each atomically
    (``out``: a :func:`output_folder`'s ``staging``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / f"{md_stem}.md", table)
    write_text_atomic(out / f"{json_stem}.json", to_json(data, indent=1))


def predictor_overrides(items: list[str]) -> dict:
    """``["chain=true", "max_targets=6", "registration.min_overlap=40"]`` → ``{"chain": True,
    "max_targets": 6, "registration": {"min_overlap": 40}}``, checked against
    :class:`~pslam.agent.prediction.config.PredictorConfig` (``SECTION.KEY`` sets a scalar of
    one of its sub-configs: features, registration, verification, corridor)."""
    from pslam.agent.prediction.predictor import PredictorConfig

    return config_overrides(PredictorConfig, items, "--predictor", "predictor")


def script_overrides(cls, items: list[str], flag: str, where: str) -> dict:
    """:func:`config_overrides` for a benchmark script: the overrides, or ``SystemExit`` with the
    one-line error."""
    try:
        return config_overrides(cls, items, flag, where)
    except CommandError as e:
        raise SystemExit(str(e)) from None


def script_config(cls, items: list[str], flag: str, where: str, **fixed):
    """``cls`` (a config dataclass) built from ``fixed`` fields and the ``flag`` overrides of a
    benchmark script (:func:`script_overrides`; its defaults elsewhere)."""
    from pslam.sim.options import dataclass_from

    return dataclass_from(cls, {**fixed, **script_overrides(cls, items, flag, where)}, where)


def config_overrides(cls, items: list[str], flag: str, where: str) -> dict:
    """``KEY=VALUE`` / ``SECTION.KEY=VALUE`` items → overrides of dataclass ``cls`` (scalar fields
    of bool, int, float or str; ``SECTION`` a dataclass-valued field), typed by the fields'
    annotations and checked by building ``cls`` with them; a :class:`CommandError` naming ``flag``
    and the item otherwise."""
    import dataclasses

    from pslam.sim.options import dataclass_from

    def scalars(c) -> dict:
        return {f.name: f.type for f in dataclasses.fields(c) if f.type in ("bool", "int", "float", "str")}

    top = scalars(cls)
    sections = {f.name: f.default_factory for f in dataclasses.fields(cls)
                if f.default_factory is not dataclasses.MISSING}
    out: dict = {}
    for item in items:
        key, sep, text = item.partition("=")
        section, dot, name = key.partition(".")
        known = scalars(sections[section]) if dot and section in sections else (top if not dot else {})
        field = name if dot else key
        if sep and dot and section in sections and field not in known:
            raise CommandError(f"{flag} {item!r}: {section} has no key {field!r}; its keys: "
                               f"{', '.join(sorted(known))}")
        if not sep or field not in known:
            raise CommandError(f"{flag} {item!r}: expected KEY=VALUE with KEY one of {', '.join(sorted(top))}, "
                               f"or SECTION.KEY with SECTION one of {', '.join(sorted(sections))}")
        kind = known[field]
        try:
            if kind == "bool":
                if text.lower() not in ("true", "false", "on", "off", "1", "0"):
                    raise ValueError(text)
                value = text.lower() in ("true", "on", "1")
            else:
                value = {"int": int, "float": float, "str": str}[kind](text)
        except ValueError:
            raise CommandError(f"{flag} {item!r}: {text!r} is not a valid {kind}") from None
        if dot:
            out.setdefault(section, {})[field] = value
        else:
            out[key] = value
    try:
        dataclass_from(cls, out, where)
    except ValueError as e:
        raise CommandError(f"{flag}: {e}") from None
    return out
