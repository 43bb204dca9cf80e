"""The goal-selection policy's network: every candidate scored by one shared network.

A candidate's logit should depend on *its* features (travel cost, frontier length, how much of it
is already predicted, ...) in the same way whichever slot it sits in; a flat MLP over all K slots
has to learn that K times. :class:`CandidateScorer` (an SB3 features extractor) embeds the global
map and the state into a context vector, scores each candidate with one MLP on
``[candidate features (scaled), context]`` and outputs ``[K scores, context]``; with
``net_arch=dict(pi=[], vf=[64, 64])`` the action head is one linear layer on that, initialised to
pass the scores through as logits (a pointer-network-like choice among frontiers, as in
MapExRL's frontier selection). Masked slots are handled by MaskablePPO's distribution.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from pslam.agent.navigation.candidates import CANDIDATE_FEATURES

#: Divisors bringing the candidate features to order 1 (metres / 10; shares, flags, sin/cos as is).
FEATURE_SCALE = {"travel_m": 10.0, "distance_m": 10.0, "frontier_m": 5.0}


class CandidateScorer(BaseFeaturesExtractor):
    """``[K candidate scores, context]`` from a goal-env observation (see the module docstring)."""

    def __init__(self, observation_space: gym.spaces.Dict, context_dim: int = 64, hidden: int = 64):
        K = int(observation_space["mask"].shape[0])
        F = int(observation_space["candidates"].shape[0]) // K
        super().__init__(observation_space, features_dim=K + context_dim)
        self.K, self.F = K, F
        scale = np.array([FEATURE_SCALE.get(name, 1.0) for name in CANDIDATE_FEATURES[:F]], np.float32)
        self.register_buffer("scale", torch.as_tensor(scale))
        c = observation_space["global_map"].shape[0]
        self.cnn = nn.Sequential(nn.Conv2d(c, 16, 5, stride=4, padding=2), nn.ReLU(),
                                 nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU(),
                                 nn.AdaptiveAvgPool2d(4), nn.Flatten())
        state_dim = int(observation_space["state"].shape[0])
        self.context = nn.Sequential(nn.Linear(32 * 16 + state_dim, context_dim), nn.ReLU())
        self.scorer = nn.Sequential(nn.Linear(F + context_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                                    nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, obs: dict) -> torch.Tensor:
        g = self.cnn(obs["global_map"].float())        # SB3 has scaled the uint8 image to [0, 1]
        ctx = self.context(torch.cat([g, obs["state"].float()], dim=1))
        feats = obs["candidates"].float().view(-1, self.K, self.F) / self.scale
        joint = torch.cat([feats, ctx[:, None, :].expand(-1, self.K, -1)], dim=2)
        scores = self.scorer(joint).squeeze(-1)
        return torch.cat([scores, ctx], dim=1)


def policy_kwargs() -> dict:
    """MaskablePPO ``policy_kwargs`` for :class:`CandidateScorer` (no hidden policy layers)."""
    return {"features_extractor_class": CandidateScorer, "net_arch": {"pi": [], "vf": [64, 64]},
            "share_features_extractor": True}


def pass_scores_through(model) -> None:
    """Initialise the action head to logits = scores (identity on the score part, zero on the
    context), so that the policy starts by ranking candidates with the scorer alone."""
    head = model.policy.action_net
    K = head.out_features
    with torch.no_grad():
        head.weight.zero_()
        head.weight[:, :K] = torch.eye(K)
        head.bias.zero_()
