"""Validation of goal-selection policies on training-distribution floors (never the evaluation seeds).

    python benchmarks/validate_policy.py goal-0 out/train-goal/checkpoints/step_34816.zip ...

Per policy (a MaskablePPO zip, or ``goal-0``: candidate 0 every step = nearest frontier): travel
(m) to 85 % correct coverage on the generated offices of generator seeds 3000–3005 (inside the
training range [1000, 10**6), outside ``pslam evaluate``'s gen:0-19), oracle mode, episode seed 0,
and their mean. Used to pick the checkpoint to ship without looking at the evaluation floors.
"""
from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np

import pslam  # noqa: F401  (registers the environments)
from pslam.learning.evaluation import load_policy, policy_episode
from pslam.sim.world.office_generator import generate_office

SEEDS = range(3000, 3006)


def main(labels: list[str]) -> int:
    for label in labels:
        model = None if label == "goal-0" else load_policy(label)
        travel = []
        for s in SEEDS:
            env = gym.make("PSlam/Office-ExploreGoal-v0", world=generate_office(s),
                           config={"explore": {"slam": "oracle", "coverage_goal": 1.0}, "max_sim_steps": 3000},
                           max_episode_steps=3000)
            travel.append(policy_episode(env, model, 0).metrics()["travel_to_85_correct_m"])
            env.close()
        reached = [v for v in travel if v is not None]
        print(label, travel, "mean", round(float(np.mean(reached)), 2) if reached else None, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:] or ["goal-0"]))
