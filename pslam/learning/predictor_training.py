"""Training data and training loop of the learned structure predictor (:mod:`pslam.agent.prediction.learned`).

**Data** (:func:`seed_samples`), in unlimited number: the generated office of a seed
(:func:`~pslam.sim.world.office_generator.generate_office`) driven along its route with exact
sensors (:func:`~pslam.eval.prediction_runs.simulate_run`; known poses), mapped incrementally
exactly as the hit-rate evaluation maps it (:class:`~pslam.eval.hitrate.EvalConfig` defaults:
0.05 m log-odds grid coarsened ×2 to the 0.1 m prediction raster, phase (1, 1)). Every
``snap_every`` scans the tri-state map is a snapshot; at up to ``per_snapshot`` of its frontier
targets (:func:`~pslam.agent.prediction.frontier.find_frontiers` on the predictable unknown space,
drawn with the seeded generator) the ``64 × 64`` crop of :func:`~pslam.agent.prediction.learned.crop_origin`
is one sample. Its label per cell: ignored (``-1``) where the crop is known; else ``2``
(unobserved) where the cell is still unknown when the run ends, else the ground truth — the world's
occupancy raster on the same cells (``1`` wall, ``0`` free).

**Held-out split**: the evaluation uses generator seeds 0-99 (``pslam eval hitrate --worlds
gen:0-4``); :func:`train_predictor` refuses them. Of the seeds given, the last
``max(1, n // 10)`` are the validation split (threshold choice); the rest train.

**Training** (:func:`train_model`): Adam, cross-entropy over the three classes (the occupied class
weighted by ``occ_weight``: wall cells are rare among the unknown ones) on the labelled
cells, batches augmented by a random one of the 8 rotations / mirrorings of the square (the same
world turned or mirrored), one CPU thread, seeded (``np.random.Generator`` + ``torch.manual_seed``):
the same seeds give the same weights. **Thresholds** (:func:`choose_thresholds`): on the
validation crops, the lowest τ in :data:`TAU_GRID` whose cell precision (among labelled cells later
observed, as the hit rate scores them) reaches :data:`TARGET_PRECISION`, per class.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pslam.agent.prediction.frontier import find_frontiers, predictable_unknown
from pslam.agent.prediction.learned import (
    FREE_CLASS,
    OCC_CLASS,
    UNOBSERVED_CLASS,
    WINDOW,
    build_unet,
    crop_origin,
    encode,
    predict_proba,
    require_torch,
)
from pslam.agent.prediction.similarity import crop_window
from pslam.core.tristate import downsample_tristate
from pslam.io.atomic import atomic_path, write_text_atomic
from pslam.io.json_out import to_json

#: Seeds the evaluation uses (never trained on).
EVAL_SEEDS = range(0, 100)
#: Candidate confidence thresholds and the precision each class must reach on validation.
TAU_GRID = (0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.93, 0.95, 0.97, 0.99)
TARGET_PRECISION = {"occ": 0.90, "free": 0.97}


@dataclass
class CropSet:
    """Samples: ``crops`` int8 ``(n, 64, 64)`` tri-state; ``labels`` int8 ``(n, 64, 64)`` (-1 ignore,
    0 free, 1 occupied, 2 unobserved); ``seeds`` int ``(n,)`` the generator seed of each."""

    crops: np.ndarray
    labels: np.ndarray
    seeds: np.ndarray

    def __len__(self) -> int:
        return len(self.crops)

    def subset(self, mask) -> CropSet:
        return CropSet(self.crops[mask], self.labels[mask], self.seeds[mask])


def seed_samples(seed: int, rng: np.random.Generator, snap_every: int = 150, per_snapshot: int = 4,
                 max_steps: int = 8000, min_labelled: int = 64) -> CropSet:
    """The crops of generated office ``seed`` (module docstring); ``min_labelled``: a crop needs at
    least this many unknown cells that are observed later."""
    from pslam.agent.slam.occupancy_grid import GridConfig, MapStore
    from pslam.eval.hitrate import EvalConfig
    from pslam.eval.prediction_runs import simulate_run
    from pslam.sim.world.office_generator import generate_office

    ec = EvalConfig()
    run = simulate_run(generate_office(int(seed)), max_steps=max_steps)
    gc = GridConfig(resolution=ec.map_resolution, bounds=run.bounds, usable_range=ec.usable_range)
    grid = MapStore(gc).new_grid()
    fs = grid.spec
    _, spec = downsample_tristate(np.full((fs.height, fs.width), -1, np.int8), ec.factor, fs, ec.offset)
    gt, _ = run.world.occupancy_raster(spec=spec)
    snaps = []
    for k in range(len(run)):
        grid.integrate_scan(run.poses[k], run.ranges[k], run.angles, run.max_range)
        if k % snap_every == snap_every - 1:
            snaps.append(downsample_tristate(grid.tri_state(), ec.factor, None, ec.offset)[0])
    final = downsample_tristate(grid.tri_state(), ec.factor, None, ec.offset)[0]
    truth = np.where(final < 0, UNOBSERVED_CLASS, gt.astype(np.int8)).astype(np.int8)
    crops, labels = [], []
    for tri in snaps:
        fronts = find_frontiers(tri, 5, predictable_unknown(tri, 100))
        if not fronts:
            continue
        for i in np.sort(rng.choice(len(fronts), min(per_snapshot, len(fronts)), replace=False)):
            win = (*crop_origin(tri, fronts[i].target), WINDOW, WINDOW)
            crop = crop_window(tri, win)
            lab = crop_window(truth, win, UNOBSERVED_CLASS)
            lab[crop >= 0] = -1
            if int(((lab == 0) | (lab == 1)).sum()) >= min_labelled:
                crops.append(crop)
                labels.append(lab)
    n = len(crops)
    shape = (0, WINDOW, WINDOW)
    return CropSet(np.array(crops, np.int8).reshape(n, WINDOW, WINDOW) if n else np.zeros(shape, np.int8),
                   np.array(labels, np.int8).reshape(n, WINDOW, WINDOW) if n else np.zeros(shape, np.int8),
                   np.full(n, int(seed), np.int64))


def make_dataset(seeds, rng_seed: int = 0, progress: bool = True, **kw) -> CropSet:
    """:func:`seed_samples` of every seed, concatenated (one generator, seeded ``rng_seed``, drawn in
    seed order); a tqdm bar over the seeds when ``progress``."""
    from tqdm import tqdm

    rng = np.random.default_rng(rng_seed)
    parts = [seed_samples(s, rng, **kw) for s in tqdm(list(seeds), desc="training data", unit="office",
                                                         disable=not progress)]
    return CropSet(np.concatenate([p.crops for p in parts]), np.concatenate([p.labels for p in parts]),
                   np.concatenate([p.seeds for p in parts]))


def _augment(torch, x, y, k: int):
    """Dihedral transform ``k`` in 0..7 of a batch: ``k % 4`` quarter turns, mirrored if ``k >= 4``."""
    x, y = torch.rot90(x, k % 4, (2, 3)), torch.rot90(y, k % 4, (1, 2))
    if k >= 4:
        x, y = torch.flip(x, (3,)), torch.flip(y, (2,))
    return x, y


def train_model(data: CropSet, epochs: int = 8, batch: int = 32, lr: float = 2e-3, seed: int = 0, base: int = 16,
                depth: int = 3, max_steps: int | None = None, progress: bool = True, occ_weight: float = 1.0):
    """Train a :func:`~pslam.agent.prediction.learned.build_unet` network on ``data``; returns
    ``(model, losses)`` (mean loss per epoch). ``max_steps``: stop after this many batches (tests).
    ``occ_weight``: weight of the occupied class in the cross-entropy (free and unobserved: 1), to
    offset how rare wall cells are among the unknown cells."""
    from tqdm import tqdm

    torch = require_torch()
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = build_unet(base, depth)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    n = len(data)
    if n == 0:
        raise ValueError("no training samples (more seeds, or a smaller snap_every)")
    n_batches = max(1, -(-n // batch))
    total = epochs * n_batches if max_steps is None else min(epochs * n_batches, int(max_steps))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=total)
    weight = torch.ones(3)
    weight[OCC_CLASS] = float(occ_weight)
    losses, done = [], 0
    model.train()
    with tqdm(total=total, desc="training", unit="batch", disable=not progress) as bar:
        for _ in range(epochs):
            perm = rng.permutation(n)
            run_loss, batches = 0.0, 0
            for b in range(n_batches):
                if done >= total:
                    break
                idx = np.sort(perm[b * batch:(b + 1) * batch])
                x = torch.from_numpy(encode(data.crops[idx]))
                y = torch.from_numpy(data.labels[idx].astype(np.int64))
                x, y = _augment(torch, x, y, int(rng.integers(8)))
                loss = torch.nn.functional.cross_entropy(model(x), y, weight=weight, ignore_index=-1)
                opt.zero_grad()
                loss.backward()
                opt.step()
                sched.step()
                lv = loss.item()
                run_loss += lv
                batches += 1
                done += 1
                bar.update(1)
                bar.set_postfix(loss=f"{lv:.3f}")
            losses.append(run_loss / max(1, batches))
            if done >= total:
                break
    model.eval()
    return model, losses


def validation_probabilities(model, data: CropSet, batch: int = 64) -> np.ndarray:
    """float32 ``(n, 3, 64, 64)`` class probabilities of ``data``'s crops."""
    return np.concatenate([predict_proba(model, data.crops[i:i + batch]) for i in range(0, len(data), batch)]) \
        if len(data) else np.zeros((0, 3, WINDOW, WINDOW), np.float32)


def choose_thresholds(prob, labels) -> dict:
    """τ per class (module docstring) with the validation precision and the share of the unknown
    crop cells predicted at each τ. ``prob``: ``(n, 3, h, w)``; ``labels``: ``(n, h, w)``."""
    unk = labels >= 0
    seen = unk & (labels != UNOBSERVED_CLASS)
    out = {}
    for name, cls in (("occ", OCC_CLASS), ("free", FREE_CLASS)):
        p = prob[:, cls]
        curve = []
        for tau in TAU_GRID:
            pred = (p >= tau) & unk
            n_seen = int((pred & seen).sum())
            prec = float(((pred & seen) & (labels == cls)).sum() / n_seen) if n_seen else float("nan")
            curve.append({"tau": tau, "precision": prec, "cells": int(pred.sum()),
                          "share_of_unknown": float(pred.sum() / max(int(unk.sum()), 1))})
        ok = [c for c in curve if c["precision"] == c["precision"] and c["precision"] >= TARGET_PRECISION[name]]
        best = ok[0] if ok else curve[-1]
        out[name] = {"tau": best["tau"], "precision": best["precision"], "share_of_unknown": best["share_of_unknown"],
                     "target_precision": TARGET_PRECISION[name], "met": bool(ok), "curve": curve}
    return out


def save_weights(path, model, meta: dict) -> Path:
    """Write ``{"state_dict", "meta"}`` to ``path`` atomically (:func:`~pslam.io.atomic.atomic_path`)."""
    torch = require_torch()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        torch.save({"state_dict": model.state_dict(), "meta": meta}, tmp)
    return path


def _seed_text(seeds: list[int]) -> str:
    """Seeds as comma-separated runs ``A-B`` of consecutive ones, in the order given
    (``[1000, 1001, 1002, 1010]`` → ``"1000-1002,1010-1010"``)."""
    runs: list[list[int]] = []
    for s in seeds:
        if runs and s == runs[-1][1] + 1:
            runs[-1][1] = s
        else:
            runs.append([s, s])
    return ",".join(f"{a}-{b}" for a, b in runs)


def train_predictor(out, seeds, epochs: int = 6, *, seed: int = 0, batch: int = 32, lr: float = 2e-3,
                    snap_every: int = 150, per_snapshot: int = 4, max_sim_steps: int = 8000,
                    max_train_steps: int | None = None, progress: bool = True, occ_weight: float = 12.0) -> dict:
    """Make the data of ``seeds``, train, choose the thresholds, write ``out/unet64.pt`` and
    ``out/training.json``, and the crops as ``out/dataset.npz``; returns the summary. ``ValueError``
    for an evaluation seed (0-99)."""
    seeds = list(dict.fromkeys(int(s) for s in seeds))       # a seed given twice counts once
    bad = sorted(set(seeds) & set(EVAL_SEEDS))
    if bad:
        raise ValueError(f"seeds {bad[:5]}{'...' if len(bad) > 5 else ''} are evaluation seeds (0-99); train on "
                         f"seeds >= 100, e.g. 1000-1199")
    if len(seeds) < 2:
        raise ValueError("need at least 2 seeds (one is the validation split)")
    t0 = time.perf_counter()
    n_val = max(1, len(seeds) // 10)
    data = make_dataset(seeds, seed, progress, snap_every=snap_every, per_snapshot=per_snapshot,
                        max_steps=max_sim_steps)
    t_data = time.perf_counter() - t0
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "dataset.npz") as tmp:       # the crops, to retrain without re-simulating
        np.savez_compressed(tmp, crops=data.crops, labels=data.labels, seeds=data.seeds)
    val_mask = np.isin(data.seeds, seeds[-n_val:])
    train, val = data.subset(~val_mask), data.subset(val_mask)
    model, losses = train_model(train, epochs, batch, lr, seed, max_steps=max_train_steps, progress=progress,
                                occ_weight=occ_weight)
    thr = choose_thresholds(validation_probabilities(model, val), val.labels) if len(val) else {
        "occ": {"tau": 0.9}, "free": {"tau": 0.97}}
    wall = time.perf_counter() - t0
    from pslam.eval.hitrate import EvalConfig

    ec = EvalConfig()
    meta = {"resolution": round(ec.map_resolution * ec.factor, 9), "window": WINDOW, "base": 16, "depth": 3,
            "tau_occ": float(thr["occ"]["tau"]), "tau_free": float(thr["free"]["tau"]),
            "train_seeds": _seed_text(seeds[:-n_val]), "val_seeds": _seed_text(seeds[-n_val:]),
            "epochs": int(epochs), "seed": int(seed), "train_crops": len(train), "val_crops": len(val),
            "occ_weight": float(occ_weight)}
    save_weights(out / "unet64.pt", model, meta)
    n_params = sum(int(p.numel()) for p in model.parameters())
    summary = {**meta, "parameters": n_params, "losses": losses, "thresholds": thr, "data_s": t_data, "wall_s": wall,
               "snap_every": snap_every, "per_snapshot": per_snapshot}
    write_text_atomic(out / "training.json", to_json(summary, indent=1))      # NaN precision → null
    return summary
