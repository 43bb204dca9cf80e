"""Learned structure predictor: a small U-Net that completes the tri-state map at frontiers.

The alternative to registration (:mod:`pslam.agent.prediction.registration`), behind the same
:class:`~pslam.agent.prediction.predictor.StructurePredictor` interface
(``PredictorConfig(method="learned")``, or ``"both"``: registration first, then the network on the
same targets). Per predictor call:

1. **targets**: the same frontier targets as the registration predictor (step 1 of
   :mod:`pslam.agent.prediction.predictor`), at most ``max_targets``;
2. **crop**: the ``WINDOW × WINDOW`` cells (64 × 64 at 0.1 m = 6.4 m) of the prediction raster
   around each target, moved ``WINDOW // 4`` cells from the target towards the centroid of the
   crop's unknown cells (:func:`crop_origin`; cells outside the raster read unknown), encoded as
   three one-hot channels occupied / free / unknown (:func:`encode`);
3. **network**: one batched forward pass of :class:`UNet` gives, per cell, the probabilities of
   three classes ``p_free``, ``p_occ`` and ``p_unobserved`` (the cell stays unknown until the run
   ends: outside the building, behind closed walls), softmax over the channel axis;
4. **hypothesis**: the predictable unknown cells of the crop where ``p_occ ≥ τ_occ`` (predicted
   occupied) or ``p_free ≥ τ_free`` (predicted free), confined to the space the frontier opens into
   as for registration (:func:`~pslam.agent.prediction.confinement.confine_to_space`), become one
   hypothesis ``h_k`` in the shared :class:`~pslam.agent.prediction.hypothesis.HypothesisLayer`
   (its ``psi`` holds the mean
   confidence of its cells, its ``transform`` is the identity) — so verification, S2, the explorers
   and the hit-rate evaluation treat it like any other.

The thresholds ``τ_occ`` / ``τ_free`` are stored with the weights: the lowest values whose
cell precision on the validation seeds reaches 0.90 (occupied) / 0.97 (free)
(:func:`pslam.learning.predictor_training.choose_thresholds`); ``PredictorConfig.learned_threshold``
overrides both. The weights (``weights/unet64.pt``, trained by ``pslam train-predictor`` on
generated offices of seeds ≥ 1000, never on the evaluation seeds 0-99) carry the raster
resolution they were trained at; a predictor on another resolution is refused (ValueError).

Frames: crops are ``[row, col]`` windows of the prediction raster (row 0 = lowest y), windows
``(r0, c0, h, w)`` in its cells. torch is imported lazily (the ``learned`` extra).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from pslam.agent.prediction.calibration import ThresholdCalibrator
from pslam.agent.prediction.confinement import confine_to_space
from pslam.agent.prediction.hypothesis import Hypothesis, HypothesisLayer
from pslam.agent.prediction.predictor import StructurePredictor, TargetAttempt
from pslam.agent.prediction.registration import RigidTransform
from pslam.agent.prediction.similarity import crop_window

#: Crop side (cells) and the class indices of the network's output.
WINDOW = 64
FREE_CLASS, OCC_CLASS, UNOBSERVED_CLASS = 0, 1, 2
#: The shipped weights (package data).
DEFAULT_WEIGHTS = Path(__file__).with_name("weights") / "unet64.pt"


def require_torch():
    """Import torch, or raise an ImportError that says which extra installs it."""
    try:
        import torch
    except ImportError as e:      # pragma: no cover - depends on the environment
        raise ImportError("PredictorConfig(method='learned'|'both') needs PyTorch: pip install 'pslam[learned]' "
                          "(or pslam[rl])") from e
    return torch


def crop_origin(tri, target, size: int = WINDOW) -> tuple[int, int]:
    """``(r0, c0)`` of the ``size × size`` crop for frontier cell ``target`` (row, col): centred on
    it, then moved ``size // 4`` cells (rounded per axis) towards the centroid of the unknown cells
    of the centred crop (unmoved when the centroid is within one cell)."""
    r, c = int(target[0]), int(target[1])
    r0, c0 = r - size // 2, c - size // 2
    unk = crop_window(np.asarray(tri, np.int8), (r0, c0, size, size)) < 0
    rr, cc = np.nonzero(unk)
    if not len(rr):
        return r0, c0
    d = np.array([rr.mean() + r0 - r + 0.5, cc.mean() + c0 - c + 0.5])
    n = float(np.hypot(*d))
    if n < 1.0:
        return r0, c0
    step = np.round(d / n * (size // 4)).astype(int)
    return r0 + int(step[0]), c0 + int(step[1])


def encode(crops) -> np.ndarray:
    """One-hot float32 ``(n, 3, h, w)`` (channels occupied, free, unknown) of int8 tri-state crops
    ``(n, h, w)``."""
    crops = np.asarray(crops, np.int8)
    return np.stack([crops == 1, crops == 0, crops < 0], 1).astype(np.float32)


def build_unet(base: int = 16, depth: int = 3):
    """The U-Net (Ronneberger et al. 2015), small: ``depth`` 2× poolings, ``base · 2^k`` channels at
    level k (capped at ``4 · base``), two 3×3 conv + BatchNorm + ReLU per level, skip connections;
    3 input channels (:func:`encode`), 3 output logits (free, occupied, unobserved). With the
    defaults about 0.3 M parameters."""
    torch = require_torch()
    nn = torch.nn

    def block(cin, cout):
        return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout),
                             nn.ReLU(inplace=True), nn.Conv2d(cout, cout, 3, padding=1, bias=False),
                             nn.BatchNorm2d(cout), nn.ReLU(inplace=True))

    class UNet(nn.Module):
        def __init__(self):
            super().__init__()
            ch = [min(base * 2 ** k, 4 * base) for k in range(depth + 1)]
            self.down = nn.ModuleList([block(3 if k == 0 else ch[k - 1], ch[k]) for k in range(depth)])
            self.bottom = block(ch[depth - 1], ch[depth])
            self.up = nn.ModuleList([nn.ConvTranspose2d(ch[k + 1], ch[k], 2, stride=2) for k in range(depth)])
            self.dec = nn.ModuleList([block(2 * ch[k], ch[k]) for k in range(depth)])
            self.head = nn.Conv2d(ch[0], 3, 1)

        def forward(self, x):
            skips = []
            for blk in self.down:
                x = blk(x)
                skips.append(x)
                x = nn.functional.max_pool2d(x, 2)
            x = self.bottom(x)
            for k in reversed(range(depth)):
                x = self.dec[k](torch.cat([self.up[k](x), skips[k]], 1))
            return self.head(x)

    return UNet()


def load_model(path=None):
    """``(model, meta)`` from a weights file written by :func:`pslam.learning.predictor_training.save_weights`
    (default: the shipped :data:`DEFAULT_WEIGHTS`); the model in eval mode on the CPU."""
    torch = require_torch()
    path = Path(path) if path else DEFAULT_WEIGHTS
    if not path.is_file():
        raise FileNotFoundError(f"learned-predictor weights not found: {path} (train them with pslam train-predictor)")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
        meta = dict(ckpt["meta"])
        for key in ("base", "depth", "resolution", "window", "tau_occ", "tau_free"):
            if key not in meta:
                raise KeyError(key)
        model = build_unet(int(meta["base"]), int(meta["depth"]))
        model.load_state_dict(ckpt["state_dict"])
    except Exception as e:       # not a torch file, no meta, wrong tensors: one line naming the file
        what = f"no {e.args[0]!r} entry" if isinstance(e, KeyError) else str(e).strip().splitlines()[0][:200]
        raise ValueError(f"{path}: not a learned-predictor weights file of pslam train-predictor "
                         f"({type(e).__name__}: {what})") from None
    model.eval()
    return model, meta


def predict_proba(model, crops, threads: int = 1) -> np.ndarray:
    """float32 ``(n, 3, h, w)`` class probabilities (free, occupied, unobserved) of int8 crops ``(n, h, w)``.

    Runs on ``threads`` torch threads (restored afterwards): a few 64 × 64 crops gain nothing from
    more, and on a loaded 2-core machine 2 threads measured 1-3 s a crop against 0.05-0.1 s on 1."""
    torch = require_torch()
    before = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        with torch.inference_mode():
            logits = model(torch.from_numpy(encode(crops)))
            return torch.softmax(logits, 1).numpy()
    finally:
        torch.set_num_threads(before)


class LearnedCompleter:
    """The network side of ``PredictorConfig(method="learned"|"both")`` on a raster ``spec``; makes
    hypotheses in the predictor's layer (module docstring). ``owner``: the
    :class:`~pslam.agent.prediction.predictor.StructurePredictor` (config, layer, ``attempted``)."""

    def __init__(self, owner: StructurePredictor):
        self.owner = owner
        config = owner.config
        self.model, self.meta = load_model(config.learned_weights or None)
        expected = float(self.meta["resolution"])
        if abs(owner.spec.resolution - expected) > 1e-6 * expected:
            raise ValueError(f"the learned predictor's weights expect a {expected:g} m prediction raster, got "
                             f"{owner.spec.resolution:g} m (use a map coarsened to {expected:g} m cells, or "
                             f"train weights for this resolution with pslam train-predictor)")
        self.window = int(self.meta["window"])
        t = float(config.learned_threshold)
        self.tau_occ = t if t > 0 else float(self.meta["tau_occ"])
        self.tau_free = t if t > 0 else float(self.meta["tau_free"])
        self.tau_bound = self.tau_occ          # the walls that bound the floor: never calibrated away
        #: per class ("free" / "occ"), the online threshold calibration of ``learned_free_precision`` /
        #: ``learned_occ_precision`` (:mod:`pslam.agent.prediction.calibration`), floored at the τ above
        self.calibrators = {}
        for name, value, target, floor in (("free", 0, config.learned_free_precision, self.tau_free),
                                           ("occ", 1, config.learned_occ_precision, self.tau_occ)):
            if target > 0:
                self.calibrators[name] = ThresholdCalibrator(owner.spec.shape, value, target, floor)
                setattr(self, f"tau_{name}", float("inf"))     # abstain until the evidence is in

    def calibration_report(self) -> dict:
        """Per calibrated class: the threshold in use (None while abstaining), and the share right
        and count of the cells observed so far at that threshold (at the validated one while
        abstaining), as the robot estimated them."""
        out = {}
        for name, cal in self.calibrators.items():
            tau = getattr(self, f"tau_{name}")
            share, n = cal.precision_at(tau if np.isfinite(tau) else cal.floor)
            out[name] = {"target": cal.target, "tau": tau if np.isfinite(tau) else None,
                         "estimated_precision": share, "observed_cells": n}
        return out

    def predict(self, tri, obs, targets, pred_unknown, step: int) -> tuple[list[Hypothesis], list[TargetAttempt]]:
        """Hypotheses at the frontier ``targets`` (one batched forward pass) on map ``tri`` (observed,
        or combined with ``chain``); cells are written only where ``obs`` is unknown. ``pred_unknown``
        (bool raster) is updated in place as cells are claimed."""
        owner, layer = self.owner, self.owner.layer
        cfg = owner.config
        for name, cal in self.calibrators.items():       # what the cells scored earlier turned out to be
            cal.observe(obs)
            setattr(self, f"tau_{name}", cal.threshold())
        if not targets:
            return [], []
        t0 = time.perf_counter()
        d = self.window
        wins = [(*crop_origin(tri, fr.target, d), d, d) for fr in targets]
        crops = np.stack([crop_window(tri, w) for w in wins])
        prob = predict_proba(self.model, crops)
        for name, cal in self.calibrators.items():
            cls = FREE_CLASS if name == "free" else OCC_CLASS
            for win, p in zip(wins, prob):
                cal.record(win, p[cls], crop_window(obs, win) < 0)
        dt = (time.perf_counter() - t0) / len(targets)
        new, attempts = [], []
        for fr, win, p in zip(targets, wins, prob):      # loop over targets (a few), not cells
            t1 = time.perf_counter()
            h = self._hypothesis(tri, obs, fr, win, p, pred_unknown, step, cfg, layer)
            if h is not None:
                new.append(h)
                pred_unknown &= layer.state < 0
            reason = "accepted" if h is not None else "too few confident cells"
            conf = float(h.psi) if h is not None else 0.0
            attempts.append(TargetAttempt(fr.target, win, conf, h is not None, None if h is None else h.id, reason,
                                          dt + time.perf_counter() - t1, 0, int(step)))
        return new, attempts

    def _hypothesis(self, tri, obs, fr, win, p, pred_unknown, step, cfg, layer: HypothesisLayer):
        r0, c0, h, w = win
        pw = crop_window(pred_unknown, win, 0)
        rr, cc = np.nonzero(pw)
        self.owner.attempted[rr + r0, cc + c0] = True
        ref = np.full((h, w), -1, np.int8)
        ref[p[OCC_CLASS] >= self.tau_bound] = 1          # the calibrated τ_occ is never below it
        ref[(p[FREE_CLASS] >= self.tau_free) & (ref < 0)] = 0
        fill = pw & (ref >= 0)
        if cfg.confine and fill.any():
            seeds = np.zeros((h, w), bool)
            fc = fr.cells - np.array([r0, c0])
            ok = (fc[:, 0] >= 0) & (fc[:, 0] < h) & (fc[:, 1] >= 0) & (fc[:, 1] < w)
            seeds[fc[ok, 0], fc[ok, 1]] = True
            fill = confine_to_space(fill, ref, crop_window(tri, win) == 0, seeds, cfg.wall_cells,
                                    self.owner.door_cells, self.owner.barrier_window(tri, win))
        if not cfg.learned_walls:          # floor only; the walls above still bounded the confinement
            fill &= ref == 0
        elif self.tau_occ > self.tau_bound:     # calibrated walls: only those sure enough are predicted
            fill &= ~((ref == 1) & (p[OCC_CLASS] < self.tau_occ))
        ii, jj = np.nonzero(fill)
        if len(ii) < self.owner.reg_config.min_gain:
            return None
        conf = float(np.maximum(p[OCC_CLASS], p[FREE_CLASS])[ii, jj].mean())
        centre = (c0 + w / 2.0, r0 + h / 2.0)
        return layer.add(obs, ii + r0, jj + c0, ref[ii, jj], conf, RigidTransform(0.0, 0.0, 0.0), win, centre, step,
                         chained=bool(tri is not obs and (crop_window(tri, win) != crop_window(obs, win)).any()),
                         target=fr.target, frontier_cells=fr.size)

