"""The parts of the ``pslam`` experiment commands that run on an executor and live nowhere lower
(the others take an ``executor`` argument themselves: :func:`pslam.eval.comparison.compare_explorers`,
:func:`~pslam.eval.comparison.compare_filters`, :func:`pslam.learning.evaluation.evaluate`)."""
from __future__ import annotations

from collections.abc import Callable, Iterator

from pslam.eval.hitrate import HITRATE_CELL, hitrate_cell
from pslam.experiments.engine import Executor


def hitrate_runs(sources: list[str], options: dict, executor: Executor,
                 serial: Callable) -> Iterator[tuple[str, str, dict]]:
    """``(source, run name, metrics)`` of ``pslam eval hitrate`` for each source, in order.

    Serially (``executor`` not parallel) each comes from ``serial(source)`` (the command's own
    run, with its progress bar, returning an :class:`~pslam.eval.hitrate.EvalResult`); in parallel
    each source is a cell ``{**options, "world": source}`` (:data:`~pslam.eval.hitrate.HITRATE_CELL`
    keys) run by :func:`~pslam.eval.hitrate.hitrate_cell` on the executor. Same metrics either way
    (NaN reads ``None`` from a worker, as in the JSON the command writes)."""
    unknown = set(options) - set(HITRATE_CELL)
    if unknown:
        raise ValueError(f"unknown hit-rate option(s) {', '.join(sorted(unknown))}")
    if not executor.parallel:
        for src in sources:
            res = serial(src)
            yield src, res.name, res.metrics
        return
    cells = [{**options, "world": src} for src in sources]
    for src, metrics in zip(sources, executor.map(hitrate_cell, cells, progress="eval hitrate")):
        metrics = dict(metrics)
        yield src, metrics.pop("name"), metrics
