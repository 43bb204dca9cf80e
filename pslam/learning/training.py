"""Training an exploration policy (``pslam train``): sb3-contrib MaskablePPO over worker processes
for the goal-selection environments (``*-ExploreGoal-v0``), stable-baselines3 PPO for the low-level
(v, ω) ones (``*-Explore-v0``; SB3's ``MultiInputPolicy``: a CNN on the map crop, an MLP on the
state).

One run lives in one folder::

    OUT/config.json          the TrainConfig (written first; a resumed run must match it)
    OUT/checkpoints/step_N.zip   model + optimizer state every ``checkpoint_every`` env steps
    OUT/checkpoints/step_N.rng   numpy / torch RNG state and the step counter at that checkpoint
    OUT/monitor/rank_K.monitor.csv   per-episode return, length, wall time (SB3 Monitor)
    OUT/tb/                  TensorBoard logs (``tensorboard --logdir OUT/tb``)
    OUT/policy.zip           the final policy (written last, atomically)
    OUT/train.json           wall time, env steps, episodes, resident memory (trainer + workers) at
                             start / end and at every checkpoint

Training worlds are generated offices drawn by *generator seed* from ``train_seeds`` (default
[1000, 10**6)); evaluation uses seeds below 1000 (``gen:0-19`` in ``pslam evaluate``), so the
policy never trains on a floor it is scored on.

``resume=True`` loads the newest checkpoint (model, optimizer state, step counter, RNG state) and
continues the same run to ``total_timesteps``; the workers' environments are re-seeded from
``seed`` and the step counter (their episode streams are not those an uninterrupted run would
have drawn, but a resumed run is itself reproducible).
"""
from __future__ import annotations

import json
import os
import pickle
import re
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from pslam.core.resources import resident_memory_mb
from pslam.io import json_out
from pslam.io.atomic import atomic_path, write_text_atomic

#: Generator seeds of the training floors, [lo, hi): never the evaluation seeds (< 1000).
TRAIN_SEEDS = (1000, 1_000_000)
#: Frontier rules a warm start can clone (see :func:`teacher_actions`).
TEACHERS = ("nearest", "prediction-aware")


def is_low_level(env_id: str) -> bool:
    """Whether ``env_id`` is a low-level (v, ω) exploration env (``PSlamExploreEnv``), not a
    goal-selection one; ``ValueError`` for an id that is neither."""
    import gymnasium as gym

    import pslam  # noqa: F401  (registers the environments)

    try:
        entry = str(gym.spec(env_id).entry_point)
    except gym.error.Error as e:
        raise ValueError(f"env_id: {e}") from None
    if entry.endswith(":PSlamExploreEnv"):
        return True
    if entry.endswith(":PSlamGoalEnv"):
        return False
    raise ValueError(f"env_id: {env_id!r} is not an exploration environment (a PSlam/*-Explore-v0 or "
                     "*-ExploreGoal-v0 id)")


def _default_env_config() -> dict:
    # the fast training mode: the true pose for mapping, the same predictor and reward
    return {"explore": {"slam": "oracle", "coverage_goal": 0.95}}


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (saved as ``config.json``).

    ``env_id``: a goal-selection environment, or a low-level (v, ω) one (then PPO, ``policy``
    ``"multi-input"`` and no warm start; ``env_config`` is the explore env's own ``config``, e.g.
    ``{"slam": "oracle"}``, and ``max_episode_steps`` counts simulator steps). ``env_config``: its
    ``config`` (the generator seeds of :data:`TRAIN_SEEDS` are set on the simulator when the world
    is random). ``total_timesteps``:
    policy decisions (macro steps) over all workers. ``n_envs``: worker processes
    (``SubprocVecEnv``; 1 = in-process). ``checkpoint_every``: env steps between checkpoints.
    ``policy``: ``"candidate"`` (:class:`~pslam.learning.policy.CandidateScorer`: one network
    scores every candidate) or ``"multi-input"`` (SB3's default CNN + MLP over the whole Dict).
    ``warm_start``: before PPO, clone a frontier rule's choices (:data:`TEACHERS`) on
    ``warm_start_steps`` decisions for ``warm_start_epochs`` passes (cross-entropy on the masked
    action distribution, Adam at ``warm_start_lr``), so that PPO starts from the explorer's level
    instead of a random policy.
    The rest are MaskablePPO's hyper-parameters (``n_steps`` per worker and rollout).
    """

    env_id: str = "PSlam/RandomOffice-ExploreGoal-v0"
    env_config: dict = field(default_factory=_default_env_config)
    total_timesteps: int = 50_000
    n_envs: int = 2
    seed: int = 0
    train_seeds: tuple[int, int] = TRAIN_SEEDS
    max_episode_steps: int = 100
    checkpoint_every: int = 2048
    n_steps: int = 256
    batch_size: int = 64
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.97
    gae_lambda: float = 0.95
    ent_coef: float = 0.01
    clip_range: float = 0.2
    policy: str = "candidate"
    warm_start: str | None = None
    warm_start_steps: int = 4000
    warm_start_epochs: int = 10
    warm_start_lr: float = 1e-3

    def __post_init__(self):
        for name in ("total_timesteps", "n_envs", "checkpoint_every", "n_steps", "batch_size", "n_epochs",
                     "max_episode_steps"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if self.policy not in ("candidate", "multi-input"):
            raise ValueError(f"policy must be 'candidate' or 'multi-input', got {self.policy!r}")
        if self.warm_start is not None and self.warm_start not in TEACHERS:
            raise ValueError(f"warm_start must be one of {', '.join(TEACHERS)} or None, got {self.warm_start!r}")
        if is_low_level(self.env_id) and (self.policy != "multi-input" or self.warm_start is not None):
            raise ValueError(f"{self.env_id} takes (v, ω) actions: policy must be 'multi-input' and there is "
                             "no warm start (both are for the goal-selection envs)")
        lo, hi = self.train_seeds
        if not 0 <= lo < hi:
            raise ValueError(f"train_seeds must be [lo, hi) with 0 <= lo < hi, got {self.train_seeds!r}")
        object.__setattr__(self, "train_seeds", (int(lo), int(hi)))

    def to_json(self) -> str:
        return json_out.to_json(asdict(self), indent=1, sort_keys=True)


@dataclass
class TrainResult:
    """What :func:`train` did: folder, steps reached, wall time (s), episodes, memory (MB)."""

    out: Path
    timesteps: int
    seconds: float
    episodes: int
    rss_start_mb: float
    rss_end_mb: float
    resumed_from: int | None


def env_config_for_training(config: TrainConfig) -> dict:
    """The env ``config`` with the training generator seeds set on the simulator."""
    env_config = json.loads(json_out.to_json(config.env_config))         # deep copy, JSON types only
    if "Random" in config.env_id:
        explore = env_config if is_low_level(config.env_id) else env_config.setdefault("explore", {})
        sim = explore.setdefault("sim", {})
        sim.setdefault("generator_seeds", list(config.train_seeds))
    return env_config


def make_env_fn(env_id: str, env_config: dict, max_episode_steps: int, monitor_path: str | None = None,
                world=None, append: bool = False):
    """A picklable constructor for a worker's environment (SB3 ``Monitor`` around it, appending
    to its CSV when ``append``)."""
    def _init():
        import gymnasium as gym
        from stable_baselines3.common.monitor import Monitor

        import pslam  # noqa: F401  (registers the environments)

        kwargs = {} if world is None else {"world": world}
        env = gym.make(env_id, config=env_config, max_episode_steps=max_episode_steps, **kwargs)
        return Monitor(env, monitor_path, override_existing=not append)
    return _init


def _rss_mb(pids) -> float:
    """Resident memory (MB) of the processes ``pids`` together (0 where it cannot be read)."""
    mb = resident_memory_mb(pids)
    return 0.0 if mb != mb else mb


def _latest_checkpoint(folder: Path) -> tuple[Path, int] | None:
    best = None
    for p in folder.glob("step_*.zip"):
        m = re.fullmatch(r"step_(\d+)\.zip", p.name)
        if m and p.with_suffix(".rng").is_file() and (best is None or int(m.group(1)) > best[1]):
            best = (p, int(m.group(1)))
    return best


def _rng_state():
    import numpy as np
    import torch

    return {"numpy": np.random.get_state(), "torch": torch.get_rng_state()}


def _set_rng_state(state) -> None:
    import numpy as np
    import torch

    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])


def _callbacks(out: Path, config: TrainConfig, total: int, progress: bool, pids, rss_samples: list):
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoint(BaseCallback):
        """Every ``checkpoint_every`` env steps: model + optimizer and the RNG state, atomically, and
        the resident memory of the trainer and its workers (``rss_samples``: [step, MB])."""

        def __init__(self):
            super().__init__()
            self.last = None

        def _on_training_start(self) -> None:
            # on the --checkpoint-every grid, also after a resume (the resumed step is saved already)
            self.last = self.num_timesteps - self.num_timesteps % config.checkpoint_every

        def _on_step(self) -> bool:
            if self.num_timesteps - self.last >= config.checkpoint_every:
                self.last = self.num_timesteps - self.num_timesteps % config.checkpoint_every
                save_checkpoint(self.model, out / "checkpoints", self.num_timesteps)
                rss_samples.append([int(self.num_timesteps), round(_rss_mb(pids), 1)])
            return True

    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.bar = None

        def _on_training_start(self) -> None:
            from tqdm import tqdm
            self.bar = tqdm(total=total, initial=self.num_timesteps, desc="train", unit="step", disable=not progress,
                            mininterval=1.0)

        def _on_step(self) -> bool:
            self.bar.update(self.num_timesteps - self.bar.n)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return [Checkpoint(), Progress()]


def teacher_actions(obs: dict, teacher: str, n_candidates: int):
    """The frontier rule's choice per environment from a batch of goal-env observations.

    ``nearest``: candidate 0 (the nearest-frontier explorer's goal). ``prediction-aware``: the
    cheapest valid candidate whose frontier is less than half trusted-predicted (the
    prediction-aware explorer skips frontiers whose unknown side a trusted hypothesis covers),
    else candidate 0.
    """
    import numpy as np

    from pslam.agent.navigation.candidates import CANDIDATE_FEATURES

    mask = np.asarray(obs["mask"]).astype(bool)
    actions = np.zeros(len(mask), np.int64)
    if teacher == "prediction-aware":
        feats = np.asarray(obs["candidates"]).reshape(len(mask), n_candidates, -1)
        untrusted = mask & (feats[:, :, CANDIDATE_FEATURES.index("trusted_share")] < 0.5)
        has = untrusted.any(1)
        actions[has] = untrusted[has].argmax(1)
    return actions


def warm_start(model, vec, config: TrainConfig, progress: bool = True) -> dict:
    """Behaviour cloning of ``config.warm_start`` on decisions collected in ``vec`` (the teacher
    drives), and the value head fitted to the teacher's discounted returns (so that PPO's first
    advantages are not noise that undoes the cloned choices); returns the final cross-entropy,
    value error and the policy's agreement with the teacher."""
    import numpy as np
    import torch
    from tqdm import tqdm

    K = int(vec.action_space.n)
    obs = vec.reset()
    buf_obs, buf_act, buf_mask, buf_rew, buf_done = [], [], [], [], []
    with tqdm(total=config.warm_start_steps, desc=f"warm start ({config.warm_start})", unit="step",
              disable=not progress, mininterval=1.0) as bar:
        while len(buf_act) * vec.num_envs < config.warm_start_steps:
            act = teacher_actions(obs, config.warm_start, K)
            buf_obs.append({k: np.array(v) for k, v in obs.items()})
            buf_act.append(act)
            buf_mask.append(np.asarray(obs["mask"]).astype(bool))
            obs, rew, done, _ = vec.step(act)
            buf_rew.append(np.asarray(rew, float))
            buf_done.append(np.asarray(done, bool))
            bar.update(vec.num_envs)
    # discounted returns of the teacher's decisions (cut at episode ends; the unfinished tail is
    # bootstrapped with nothing), the value head's regression target
    rew, done = np.stack(buf_rew), np.stack(buf_done)          # (T, n_envs)
    ret = np.zeros_like(rew)
    running = np.zeros(rew.shape[1])
    for t in range(len(rew) - 1, -1, -1):
        running = rew[t] + config.gamma * running * ~done[t]
        ret[t] = running
    # (T, n_envs) -> time-major flattening, as the observations below
    data = {k: np.concatenate([b[k] for b in buf_obs]) for k in buf_obs[0]}
    actions = np.concatenate(buf_act)
    masks = np.concatenate(buf_mask)
    returns = ret.reshape(-1)
    policy = model.policy
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.warm_start_lr)   # its own, not PPO's
    n = len(actions)
    rng = np.random.default_rng(config.seed)
    loss = value_loss = float("nan")
    for _ in range(config.warm_start_epochs):
        for idx in np.array_split(rng.permutation(n), max(1, n // config.batch_size)):
            o, _ = policy.obs_to_tensor({k: v[idx] for k, v in data.items()})
            values, log_prob, _ = policy.evaluate_actions(o, torch.as_tensor(actions[idx], device=policy.device),
                                                          action_masks=masks[idx])
            nll = -log_prob.mean()
            vloss = torch.nn.functional.mse_loss(values.flatten(),
                                                 torch.as_tensor(returns[idx], dtype=torch.float32))
            optimizer.zero_grad()
            (nll + 0.5 * vloss / max(float(np.var(returns)), 1e-6)).backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
            optimizer.step()
            loss, value_loss = float(nll.detach()), float(vloss.detach())
    with torch.no_grad():
        o, _ = policy.obs_to_tensor(data)
        chosen = policy.get_distribution(o, action_masks=masks).get_actions(deterministic=True).cpu().numpy()
    return {"decisions": int(n), "cross_entropy": round(loss, 4), "value_mse": round(value_loss, 3),
            "return_var": round(float(np.var(returns)), 3), "agreement": round(float(np.mean(chosen == actions)), 4)}


def save_checkpoint(model, folder: Path, step: int) -> Path:
    """``folder/step_N.zip`` (model, optimizer) and ``step_N.rng`` (RNG state), each atomic; the
    ``.rng`` file is written last, so a checkpoint counts only once both are complete."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"step_{step}.zip"
    with atomic_path(path) as tmp:
        model.save(tmp)
    with atomic_path(path.with_suffix(".rng")) as tmp:
        tmp.write_bytes(pickle.dumps({"step": step, **_rng_state()}))
    return path


def build_vec_env(config: TrainConfig, out: Path, seed: int, append: bool = False):
    """The workers: ``SubprocVecEnv`` for ``n_envs`` > 1 (else in-process), seeded with ``seed``."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    env_config = env_config_for_training(config)
    (out / "monitor").mkdir(parents=True, exist_ok=True)
    fns = [make_env_fn(config.env_id, env_config, config.max_episode_steps, str(out / "monitor" / f"rank_{k}"),
                       append=append) for k in range(config.n_envs)]
    vec = SubprocVecEnv(fns, start_method="spawn") if config.n_envs > 1 else DummyVecEnv(fns)
    vec.seed(seed)
    return vec


def check_run_folder(config: TrainConfig, out, resume: bool) -> None:
    """The checks :func:`train` starts with, changing nothing (``pslam train`` runs them before
    it touches ``out``): ``ValueError`` when ``out`` holds another run's config, or a run and no
    ``resume``, or no run (no ``config.json``) and ``resume``."""
    out = Path(out)
    cfg_file = out / "config.json"
    if cfg_file.exists():
        saved = json.loads(cfg_file.read_text())
        mine = json.loads(config.to_json())
        changed = sorted(k for k in set(saved) | set(mine) if k != "total_timesteps" and saved.get(k) != mine.get(k))
        if changed:
            raise ValueError(f"{out}: holds a run with another config ({', '.join(changed)} differ); "
                             "use a new --out")
        if not resume:
            raise ValueError(f"{out}: holds a run already; --resume continues it, or use a new --out")
    elif resume:
        raise ValueError(f"{out}: no run to resume (no config.json)")


def train(config: TrainConfig, out, *, resume: bool = False, progress: bool = True) -> TrainResult:
    """Train (or, with ``resume``, continue) a policy into ``out``: MaskablePPO for a goal-selection
    env, PPO for a low-level one.

    Raises ``ValueError`` when ``out`` holds another run's config, or a finished run and no
    ``resume`` / a larger ``total_timesteps``, or when ``resume`` finds no checkpoint.
    """
    if is_low_level(config.env_id):
        from stable_baselines3 import PPO as Algorithm
    else:
        from sb3_contrib import MaskablePPO as Algorithm

    out = Path(out)
    check_run_folder(config, out, resume)
    cfg_file = out / "config.json"
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(cfg_file, config.to_json())

    start = time.perf_counter()
    ckpt = _latest_checkpoint(out / "checkpoints") if resume else None
    if resume and ckpt is None:
        raise ValueError(f"{out}: no complete checkpoint to resume from")
    done = ckpt[1] if ckpt else 0
    vec = build_vec_env(config, out, config.seed + done, append=bool(ckpt))
    pids = [os.getpid()] + [p.pid for p in getattr(vec, "processes", [])]
    rss_start = _rss_mb(pids)
    if ckpt:
        model = Algorithm.load(ckpt[0], env=vec, tensorboard_log=str(out / "tb"))
        _set_rng_state(pickle.loads(ckpt[0].with_suffix(".rng").read_bytes()))
    else:
        from pslam.learning.policy import pass_scores_through, policy_kwargs

        extra = {"policy_kwargs": policy_kwargs()} if config.policy == "candidate" else {}
        model = Algorithm("MultiInputPolicy", vec, n_steps=config.n_steps, batch_size=config.batch_size,
                            n_epochs=config.n_epochs, learning_rate=config.learning_rate, gamma=config.gamma,
                            gae_lambda=config.gae_lambda, ent_coef=config.ent_coef, clip_range=config.clip_range,
                            seed=config.seed, tensorboard_log=str(out / "tb"), verbose=0, **extra)
        if config.policy == "candidate":
            pass_scores_through(model)
    remaining = config.total_timesteps - model.num_timesteps
    rss_samples: list = [[int(model.num_timesteps), round(rss_start, 1)]]
    try:
        if config.warm_start and not ckpt:
            cloned = warm_start(model, vec, config, progress)
            write_text_atomic(out / "warm_start.json", json_out.to_json(cloned, indent=1))
        if remaining > 0:
            model.learn(remaining, callback=_callbacks(out, config, config.total_timesteps, progress, pids,
                                                       rss_samples),
                        reset_num_timesteps=not ckpt, tb_log_name="run")
        rss_end = _rss_mb(pids)
        save_checkpoint(model, out / "checkpoints", model.num_timesteps)
        with atomic_path(out / "policy.zip") as tmp:
            model.save(tmp)
    finally:
        vec.close()
    seconds = time.perf_counter() - start
    episodes = sum(max(0, len(p.read_text().splitlines()) - 2) for p in (out / "monitor").glob("*.monitor.csv"))
    result = TrainResult(out, int(model.num_timesteps), seconds, episodes, rss_start, rss_end,
                         ckpt[1] if ckpt else None)
    log = out / "train.json"
    history = json.loads(log.read_text())["sessions"] if log.exists() else []
    history.append({"timesteps": result.timesteps, "seconds": round(seconds, 1), "resumed_from": result.resumed_from,
                    "rss_start_mb": round(rss_start, 1), "rss_end_mb": round(rss_end, 1),
                    "rss_mb_by_step": [r for r in rss_samples if r[0] != result.timesteps]
                    + [[result.timesteps, round(rss_end, 1)]]})
    write_text_atomic(log, json_out.to_json({"timesteps": result.timesteps, "episodes": episodes,
                                       "seconds_total": round(sum(h["seconds"] for h in history), 1),
                                       "sessions": history}, indent=1))
    return result
