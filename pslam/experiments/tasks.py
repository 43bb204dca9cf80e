"""The tasks a sweep can run: one cell of each is a plain-data dict, and one function runs it.

========  ====================================================  =================================================
task      one cell                                              runs
========  ====================================================  =================================================
hitrate   a known-pose prediction run of one source (world/log) :func:`pslam.eval.hitrate.hitrate_cell`
explore   an exploration episode: explorer × world × seed       :func:`pslam.eval.comparison.explore_episode`
filters   a scripted drive with P-SLAM or plain RBPF            :func:`pslam.eval.comparison.filter_run`
evaluate  a policy (or explorer) episode of ``pslam evaluate``  :func:`pslam.learning.evaluation.episode_metrics`
========  ====================================================  =================================================

A cell's fields and their defaults are :attr:`Task.fields` (the defaults of the matching
``pslam`` command). ``world`` is a built-in world name, a world / ROS map YAML, ``gen:N`` or, for
``hitrate``, a data-set log name or a CARMEN log path. ``predictor`` holds
:class:`~pslam.agent.prediction.config.PredictorConfig` overrides, ``env`` explore-env config
overrides (:data:`pslam.tasks.explore_env.EXPLORE_CONFIG`; ``env.sim`` those of
:data:`pslam.sim.slam_env.DEFAULT_CONFIG`); both are checked key by key before anything runs
(:func:`check_cell`), down to ``env.sim.KEY`` (the sensor and robot dicts below that are checked
by the environment when the cell runs: a bad key there fails that cell, recorded). The runners
are named by import path and imported in the worker, so parsing a spec loads none of them.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass

#: The explorers an ``explore`` cell knows (:data:`pslam.eval.episodes.EXPLORERS`).
EXPLORE_EXPLORERS = ("frontier", "prediction-aware", "route")
#: The explorers an ``evaluate`` cell knows (``policy`` and :data:`pslam.learning.evaluation.BASELINES`).
EVALUATE_EXPLORERS = ("policy", "frontier", "prediction-aware", "goal-0")


@dataclass(frozen=True)
class Task:
    """A sweep task: ``fields`` (name → default) of its cells, ``runner`` (``module:function``
    taking the cell dict and returning JSON-ready metrics), ``headline`` (dotted metric paths for
    the table, the first the default plot's y), ``choices`` (fields with a fixed set of values)."""

    name: str
    fields: dict
    runner: str
    headline: tuple[str, ...]
    choices: dict

    def run(self, cell: dict) -> dict:
        """Run one cell here (import the runner, call it)."""
        module, func = self.runner.split(":")
        return getattr(importlib.import_module(module), func)(cell)


_EXPLORE = {"world": "office", "explorer": "frontier", "seed": 0, "particles": 30, "max_steps": 4000,
            "psi_trust": 0.8, "psi_trust_chained": None, "predict_every": None, "predictor": {}, "env": {}}

TASKS = {t.name: t for t in (
    Task("hitrate", {"world": "office", "every": 10, "psi": None, "window": None, "include_walls": False,
                     "phase": None, "predictor": {}, "route": None, "max_steps": 8000, "max_scans": None,
                     "stride": 1},
         "pslam.eval.hitrate:hitrate_cell",
         ("hit.strict.occupied.precision", "hit.strict.accuracy", "ground_truth.strict.occupied.recall",
          "hypotheses.hit_rate", "area.predicted_m2"), {"phase": (None, 0, 1)}),
    Task("explore", _EXPLORE, "pslam.eval.comparison:explore_episode",
         ("travel_to_85_combined_m", "final_coverage", "final_coverage_correct", "ate_m", "first_prediction_hit_rate",
          "steps"), {"explorer": EXPLORE_EXPLORERS}),
    Task("filters", {"world": "office", "filter": "pslam", "seed": 0, "particles": 30, "max_steps": 1500,
                     "proposal": "improved"},
         "pslam.eval.comparison:filter_run", ("ate_m", "map_iou", "steps"),
         {"filter": ("rbpf", "pslam"), "proposal": ("improved", "motion")}),
    Task("evaluate", {"policy": "shipped", "world": "gen:0", "explorer": "frontier", "seed": 0, "particles": 30,
                      "max_steps": 4000, "env": {}},
         "pslam.experiments.tasks:evaluate_cell",
         ("travel_to_85_correct_m", "final_coverage_correct", "ate_m", "collisions"),
         {"explorer": EVALUATE_EXPLORERS}),
)}


def run_task_cell(job: tuple[str, dict]) -> dict:
    """The executor's function for a sweep: ``job = (task name, cell)``, both plain data."""
    name, cell = job
    return TASKS[name].run(cell)


def evaluate_cell(cell: dict) -> dict:
    """An ``evaluate`` cell: ``policy: shipped`` resolved on the worker (each machine's install)."""
    from pslam.learning.evaluation import episode_metrics, shipped_policy_path

    if cell["explorer"] == "policy" and cell.get("policy") in (None, "shipped"):
        path = shipped_policy_path()
        if path is None:
            raise ValueError("policy: shipped, but no policy is shipped with this install")
        cell = {**cell, "policy": str(path)}
    return episode_metrics(cell)


def _check_type(where: str, value, default) -> None:
    """``value`` against the type of ``default`` (:func:`pslam.sim.options.check_option`'s rules;
    a None default takes any scalar, not a dict or list)."""
    from pslam.sim.options import check_option

    if default is None:
        if isinstance(value, (dict, list)):
            raise ValueError(f"{where}: expected a scalar, got {value!r}")
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise ValueError(f"{where}: expected a string, got {value!r}")
    elif not isinstance(default, dict):
        check_option(default, value, where)


def check_predictor(where: str, overrides: dict) -> None:
    """``overrides`` are known :class:`PredictorConfig` fields with valid values
    (:func:`pslam.sim.options.dataclass_from`, as the exploration envs check them)."""
    from pslam.agent.prediction.predictor import PredictorConfig
    from pslam.sim.options import dataclass_from

    try:
        dataclass_from(PredictorConfig, overrides, where)
    except ValueError as e:                          # its messages name the path as config.WHERE...
        raise ValueError(str(e).removeprefix("config.")) from None


def check_env(where: str, overrides: dict) -> None:
    """``overrides`` merge into the explore env's config (and ``sim`` into the simulator's)."""
    from pslam.sim.options import merge_config
    from pslam.sim.slam_env import DEFAULT_CONFIG
    from pslam.tasks.explore_env import EXPLORE_CONFIG

    merge_config(EXPLORE_CONFIG, overrides, where)
    merge_config(DEFAULT_CONFIG, overrides.get("sim") or {}, f"{where}.sim")
    check_predictor(f"{where}.predictor", overrides.get("predictor") or {})


def check_cell(task: Task, cell: dict, where: str = "cell") -> None:
    """A cell's every field is known and of the default's type, choices hold, counts are >= 1,
    ``predictor`` / ``env`` overrides are known keys; ``ValueError`` naming the field otherwise."""
    for key, value in cell.items():
        if key not in task.fields:
            raise ValueError(f"{where}.{key}: unknown field of a {task.name} cell (known: {', '.join(task.fields)})")
        _check_type(f"{where}.{key}", value, task.fields[key])
        if key in task.choices and value not in task.choices[key]:
            raise ValueError(f"{where}.{key}: {value!r} is not one of {', '.join(map(str, task.choices[key]))}")
        if key in ("particles", "max_steps", "every", "stride", "max_scans", "predict_every") and value is not None \
                and value < 1:
            raise ValueError(f"{where}.{key}: must be >= 1, got {value}")
    check_predictor(f"{where}.predictor", cell.get("predictor") or {})
    if "env" in task.fields:
        check_env(f"{where}.env", cell.get("env") or {})
    from pslam.eval.sources import generator_seed

    try:
        generator_seed(str(cell.get("world", "")))
    except ValueError as e:
        raise ValueError(f"{where}.world: {e} (or gen:A-B in an axis)") from None
