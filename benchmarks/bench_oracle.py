"""Fast training mode: steps per second of PSlam/Office-Explore-v0 with ``config={"slam": "oracle"}``
(mapping at the true pose, no particle filter) against the default RBPF mode, with the share of
each part of ``env.step``: physics + sensors (the simulator's step), mapping (the agent's step
without the predictor: scan integration and map views; for RBPF the whole filter), the structure
predictor, reward + observation + info, and the rest (wrappers, map copies). The actions come from
a frontier explorer on the agent's map (its planning time is reported apart: it is the policy, not
the env) or are uniformly random.

    taskset -c 1 python benchmarks/bench_oracle.py [--steps 1500] [--rbpf-steps 200] [--particles 30]
        [--policy frontier|random] [--seed 0] [--predict-every 10] [--warmup 300] [--repeat 1]

Rows: oracle, oracle without the predictor, rbpf. One core (pslam's numba kernels use no threads).
Each row first runs an untimed ``--warmup`` episode (seed + 1): on a cold numba cache (the first
run after an install or a code change) the first predictor calls' compilation otherwise counted
~1.7 ms a call over a 1,500-step run (frontiers 2.58 instead of 0.9 ms a call), which a training
run of hours does not see. ``--repeat N`` runs every row N times (the same episode) and ends with
each row's median steps/s: this VM's speed moves by ±30 % from run to run.
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
from bench_explore import timed  # noqa: E402  (the same method timer; benchmarks/ is on sys.path when run)

import pslam  # noqa: F401  (registers the environments)
from pslam.agent.navigation.exploration import FrontierExplorer


def run(env_id: str, config: dict, steps: int, policy: str, seed: int) -> dict:
    env = gym.make(env_id, config={**config, "coverage_goal": 1.0}, max_episode_steps=None)
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    t: dict[str, float] = {}
    timed(base.sim, "step", t, "sim")
    timed(base.agent, "observe", t, "agent")
    if base.agent.predictor is not None:
        timed(base.agent.predictor, "step", t, "predict")
    for name in ("_score", "_observation", "_info"):
        timed(base, name, t, "reward")
    ex = FrontierExplorer()
    rng = np.random.default_rng(seed)
    env_time = policy_time = 0.0
    n = 0
    for _ in range(steps):
        t0 = time.perf_counter()
        if policy == "frontier":
            observed, _, spec = base.agent.combined()
            action = ex(observed, spec, info["pose_estimate"])
            if ex.finished:
                break
        else:
            action = rng.uniform(-1, 1, 2).astype(np.float32)
        t1 = time.perf_counter()
        obs, r, term, trunc, info = env.step(action)
        env_time += time.perf_counter() - t1
        policy_time += t1 - t0
        n += 1
    pt = dict(base.agent.predictor.timing) if base.agent.predictor is not None else {}
    env.close()
    predict = t.get("predict", 0.0)
    parts = {"sim": t["sim"], "mapping": t["agent"] - predict, "predictor": predict, "reward+obs": t["reward"]}
    parts["rest"] = env_time - sum(parts.values())
    return {"steps": n, "env_time": env_time, "policy_ms": 1e3 * policy_time / max(n, 1), "parts": parts,
            "coverage": info["coverage_observed"], "predictor_timing": pt}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="PSlam/Office-Explore-v0")
    ap.add_argument("--steps", type=int, default=1500, help="steps of the oracle runs")
    ap.add_argument("--rbpf-steps", type=int, default=200, help="steps of the rbpf run (0: skip it)")
    ap.add_argument("--particles", type=int, default=30)
    ap.add_argument("--policy", choices=("frontier", "random"), default="frontier")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--predict-every", type=int, default=10, help="steps between predictor calls (all rows)")
    ap.add_argument("--repeat", type=int, default=1, help="runs of every row; the median steps/s is reported too")
    ap.add_argument("--warmup", type=int, default=300,
                    help="steps of an untimed episode per row first (another seed), so that numba's first-call "
                         "compilation and cache loading are not timed (0: time them too)")
    args = ap.parse_args()
    k = {"predict_every": args.predict_every}
    rows = [("oracle", {"slam": "oracle", **k}, args.steps),
            ("oracle, no predictor", {"slam": "oracle", "prediction": False}, args.steps)]
    if args.rbpf_steps > 0:
        rows.append((f"rbpf, {args.particles} particles", {"particles": args.particles, **k}, args.rbpf_steps))
    print(f"# {args.env}, {args.policy} actions, seed {args.seed}, predictor every {args.predict_every} steps, "
          f"coverage goal off")
    print(f"{'mode':>24s} {'steps':>6s} {'steps/s':>8s} {'ms/step':>8s}   ms/step: sim / mapping / predictor / "
          f"reward+obs / rest   (policy ms/step, observed coverage at the end)")
    if args.warmup > 0:     # numba's first calls (compilation or cache loading) are not a training run's steady state
        for _, config, _ in rows:
            run(args.env, config, args.warmup, args.policy, args.seed + 1)
    rates: dict[str, list[float]] = {}
    for label, config, steps in [r for _ in range(max(args.repeat, 1)) for r in rows]:
        res = run(args.env, config, steps, args.policy, args.seed)
        n, et = res["steps"], res["env_time"]
        rates.setdefault(label, []).append(n / et)
        ms = "  / ".join(f"{1e3 * v / n:5.3f}" for v in res["parts"].values())
        print(f"{label:>24s} {n:6d} {n / et:8.1f} {1e3 * et / n:8.3f}   {ms}   ({res['policy_ms']:.2f}, "
              f"{res['coverage']:.0%})")
        pt = res["predictor_timing"]
        if pt.get("calls"):
            parts = ", ".join(f"{key} {1e3 * pt[key] / pt['calls']:.2f}" for key in
                              ("verify", "frontiers", "features", "register", "hypothesis", "total"))
            print(f"{'':>24s} predictor ms per call ({pt['calls']} calls): {parts}")
    if args.repeat > 1:
        for label, r in rates.items():
            print(f"{label:>24s} median {np.median(r):.1f} steps/s over {len(r)} runs "
                  f"({', '.join(f'{v:.0f}' for v in r)})")


if __name__ == "__main__":
    main()
