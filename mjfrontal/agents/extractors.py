"""The Table I network as stable-baselines3's feature extractor, the one every agent trains (DQN and PPO; the
faster computation of the same function is :mod:`.fast_extractor`'s)."""
from __future__ import annotations

from typing import cast

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from .network import TableINet

FREEZE = ("none", "convolutions", "trunk")  # what an extractor's training can keep fixed (FastDoubleDQN.freeze)


class TableIExtractor(BaseFeaturesExtractor):
    """Table I up to its 64-unit layer; SB3's Q head (``net_arch=[]``) adds the final dense 5."""

    def __init__(self, observation_space: spaces.Box):
        super().__init__(observation_space, features_dim=64)
        net = TableINet()
        self.features: nn.Sequential = net.features
        self.hidden = cast(nn.Sequential, net.head[:-1])  # a slice of a Sequential is one

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """SB3's entry: (N, 3, 64, 64) images scaled to [0, 1]."""
        return self.hidden(flatten_maps(self.features(x)))


def flatten_maps(x: torch.Tensor) -> torch.Tensor:
    """The last conv block's (N, C, H, W) maps as the dense layers' float input, (height, width, channel)
    order as Keras flattens (see TableINet)."""
    return x.float().permute(0, 2, 3, 1).flatten(1)


def table_i_policy_kwargs() -> dict:
    return {"features_extractor_class": TableIExtractor, "net_arch": [], "normalize_images": True}
