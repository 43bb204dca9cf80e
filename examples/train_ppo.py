"""Train an exploration policy with stable-baselines3 PPO on a P-SLAM exploration environment.

    pip install torch==2.13.0 && pip install -e ".[rl]"
    python examples/train_ppo.py --env PSlam/RandomOffice-Explore-v0 --timesteps 100000 --out out/ppo

The policy sees only the agent's own map crop and state vector (MultiInputPolicy: a CNN on the
(4, 64, 64) map, an MLP on the state); the reward is the map-accuracy reward of
:class:`pslam.tasks.explore_env.PSlamExploreEnv`, so a policy learns to go where prediction
cannot help. The script saves the model and prints the return and coverage of one greedy episode.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import pslam  # noqa: F401  (registers the environments)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="PSlam/Office-Explore-v0")
    ap.add_argument("--timesteps", type=int, default=100_000)
    ap.add_argument("--particles", type=int, default=10, help="RBPF particles inside the env (default: 10)")
    ap.add_argument("--max-episode-steps", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/ppo")
    args = ap.parse_args()
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor

    def make():
        return Monitor(gym.make(args.env, config={"particles": args.particles},
                                max_episode_steps=args.max_episode_steps))

    env = make()
    model = PPO("MultiInputPolicy", env, n_steps=512, batch_size=128, seed=args.seed, device="cpu", verbose=1)
    model.learn(total_timesteps=args.timesteps, progress_bar=False)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "ppo_explore")
    obs, info = env.reset(seed=args.seed + 1000)
    ret, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, r, terminated, truncated, info = env.step(action.astype(np.float32))
        ret += r
        done = terminated or truncated
    print(f"greedy episode: return {ret:.1f}, combined coverage {info['coverage']:.3f}, "
          f"collisions {info['collision']}, saved {out / 'ppo_explore.zip'}")


if __name__ == "__main__":
    main()
