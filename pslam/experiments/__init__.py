"""Experiments at scale: sweeps over worlds, seeds, explorers and configs, on one machine or a Ray
cluster, resumable, with the numbers of a serial run.

* :mod:`~pslam.experiments.engine`: the executors (serial, local processes, Ray) behind one
  interface, used by ``pslam sweep`` and by the ``--workers`` / ``--ray`` options of ``pslam eval
  hitrate``, ``pslam compare explorers|filters`` and ``pslam evaluate``;
* :mod:`~pslam.experiments.tasks`: what one cell of each task is and which function runs it;
* :mod:`~pslam.experiments.spec`: the YAML spec of a sweep, parsed and checked before anything runs;
* :mod:`~pslam.experiments.sweep`: grid, results file (JSON lines), resume;
* :mod:`~pslam.experiments.report`: ``table.md`` and ``plot.png`` at the end.

This layer sits between :mod:`pslam.cli` and :mod:`pslam.learning`: it may import everything
below it (the ``evaluate`` task runs :mod:`pslam.learning`'s episodes), and nothing below it
imports it — the lower layers take an executor as an argument.
"""
