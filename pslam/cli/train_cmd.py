"""``pslam train``: train an exploration policy (sb3-contrib MaskablePPO on a goal-selection env;
SB3 PPO on a low-level (v, ω) env).

    pslam train --out DIR [--env ID] [--timesteps N] [--envs N] [--seed S] [--slam oracle|rbpf] [--resume]

Trains on generated offices whose generator seeds lie in [1000, 10**6) (evaluation uses seeds
below 1000), in the fast ``oracle`` mode by default (mapping with the true pose; the predictor and
the reward are those of the real agent). Writes checkpoints, TensorBoard logs, the workers'
episode logs, ``policy.zip``, ``train.json`` and ``learning_curve.png`` into ``DIR``
(:mod:`pslam.learning.training`). ``--resume`` continues the run in ``DIR`` from its newest
checkpoint up to ``--timesteps``.
"""
from __future__ import annotations

from pslam.cli.common import output_folder
from pslam.io.json_out import to_json


def register(sub) -> None:
    p = sub.add_parser("train", help="train an exploration policy (MaskablePPO on goals, PPO on (v, w))",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out/train", help="run folder (default: out/train)")
    p.add_argument("--env", default="PSlam/RandomOffice-ExploreGoal-v0",
                   help="exploration environment id: a goal-selection one (MaskablePPO) or a low-level "
                        "PSlam/*-Explore-v0 one (PPO) (default: PSlam/RandomOffice-ExploreGoal-v0)")
    p.add_argument("--timesteps", type=int, default=50_000,
                   help="policy decisions (env steps) in all (default: 50000)")
    p.add_argument("--max-episode-steps", type=int, default=None,
                   help="env steps an episode (default: 100 goal choices, or 1000 simulator steps for a "
                        "low-level env)")
    p.add_argument("--envs", type=int, default=None, help="worker processes (default: the CPU count)")
    p.add_argument("--seed", type=int, default=0, help="seed of the run (default: 0)")
    p.add_argument("--slam", choices=("oracle", "rbpf"), default="oracle",
                   help="mapping inside the env: oracle (true pose, fast; default) or rbpf (the real filter)")
    p.add_argument("--particles", type=int, default=None, help="RBPF particles with --slam rbpf (default: the env's)")
    p.add_argument("--checkpoint-every", type=int, default=2048, help="env steps between checkpoints (default: 2048)")
    p.add_argument("--n-steps", type=int, default=256, help="PPO rollout length per worker (default: 256)")
    p.add_argument("--warm-start", choices=("nearest", "prediction-aware"), default=None,
                   help="clone a frontier rule's choices before PPO (behaviour cloning), so that training starts "
                        "from the explorer's level")
    p.add_argument("--warm-start-steps", type=int, default=4000, help="decisions the warm start clones (default: 4000)")
    p.add_argument("--learning-rate", type=float, default=3e-4, help="Adam learning rate (default: 3e-4)")
    p.add_argument("--ent-coef", type=float, default=0.01, help="entropy bonus (default: 0.01)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its newest checkpoint")
    p.set_defaults(handler=run_train)


def run_train(args) -> int:
    import os

    from pslam.cli.common import CommandError

    try:
        from pslam.learning.curves import write_learning_curve
        from pslam.learning.training import TrainConfig, check_run_folder, is_low_level, train
    except ImportError as e:
        raise CommandError(f"pslam train needs the rl extra (pip install -e \".[rl]\"): {e}") from None
    explore = {"slam": args.slam, "coverage_goal": 0.95}
    if args.particles is not None:
        if args.particles < 1:
            raise CommandError(f"--particles must be >= 1, got {args.particles}")
        explore["particles"] = args.particles
    try:
        low = is_low_level(args.env)
    except ValueError as e:
        raise CommandError(f"--env: {e}") from None
    if low and args.warm_start:
        raise CommandError(f"--warm-start: only for goal-selection envs; {args.env} takes (v, w) actions")
    steps = args.max_episode_steps or (1000 if low else 100)
    config = TrainConfig(env_id=args.env, env_config=explore if low else {"explore": explore},
                         total_timesteps=args.timesteps, max_episode_steps=steps,
                         policy="multi-input" if low else "candidate",
                         n_envs=args.envs or os.cpu_count() or 1, seed=args.seed,
                         checkpoint_every=args.checkpoint_every, n_steps=args.n_steps, warm_start=args.warm_start,
                         warm_start_steps=args.warm_start_steps, learning_rate=args.learning_rate,
                         ent_coef=args.ent_coef)
    # the run lives in its folder (checkpoints, --resume): checked up front, manifest at the end
    with output_folder(args, "train", in_place_marker="config.json",
                       check=lambda out: check_run_folder(config, out, args.resume)) as run:
        result = train(config, run.staging, resume=args.resume)
        write_learning_curve(result.out)
        print(to_json({"out": str(result.out), "timesteps": result.timesteps, "episodes": result.episodes,
                       "wall_s": round(result.seconds, 1), "resumed_from": result.resumed_from,
                       "rss_start_mb": round(result.rss_start_mb, 1), "rss_end_mb": round(result.rss_end_mb, 1)}))
    print(f"tensorboard --logdir {result.out / 'tb'}")
    return 0
