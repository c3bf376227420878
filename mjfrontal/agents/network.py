"""The paper's Table I CNN (under 70k parameters), laid out so the authors' Keras weights load unchanged."""
from __future__ import annotations

from typing import Protocol

import torch
from torch import nn

# The authors' input normalisation: BGR float minus this mean (B, G, R).
KERAS_BGR_MEAN = (109.0, 114.0, 131.0)
BN_EPS = 1e-3  # Keras' BatchNormalization default


def _block(c_in: int, c_out: int, kernel: int, stride: int) -> list[nn.Module]:
    return [nn.Conv2d(c_in, c_out, kernel, stride=stride), nn.BatchNorm2d(c_out, eps=BN_EPS), nn.ReLU(),
            nn.MaxPool2d(2)]


class TableINet(nn.Module):
    """conv5x5/2 16 -> BN -> relu -> pool, conv3x3 32 (same), conv3x3 64 (same), dense 128, 64, n_outputs.

    Input: (N, 3, 64, 64) float. The flatten runs over (height, width, channel), channel fastest, as Keras'
    Flatten does on its channel-last maps, so dense weights import without reordering.
    """

    def __init__(self, n_outputs: int = 5):
        super().__init__()
        self.features = nn.Sequential(*_block(3, 16, 5, 2), *_block(16, 32, 3, 1), *_block(32, 64, 3, 1))
        self.head = nn.Sequential(nn.Linear(2 * 2 * 64, 128), nn.ReLU(), nn.Linear(128, 64), nn.ReLU(),
                                  nn.Linear(64, n_outputs))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.features(x)
        return self.head(x.permute(0, 2, 3, 1).flatten(1))


def keras_preprocess(obs_rgb: torch.Tensor) -> torch.Tensor:
    """(N, 64, 64, 3) RGB uint8 observations -> the authors' network input: (N, 3, 64, 64) BGR float minus mean."""
    bgr = obs_rgb.flip(-1).to(torch.float32) - torch.tensor(KERAS_BGR_MEAN, device=obs_rgb.device)
    return bgr.permute(0, 3, 1, 2)


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


class TableITrunk(Protocol):
    """An extractor carrying Table I's convolutions and hidden dense layers (agents.extractors.TableIExtractor)."""
    features: nn.Sequential
    hidden: nn.Sequential


def standalone_net(extractor: TableITrunk, output: nn.Module) -> TableINet:
    """A standalone TableINet (eval mode) carrying the weights of an SB3 policy built on Table I: the features
    and the two hidden dense layers of its ``extractor`` (``.features``, ``.hidden``), and its ``output`` layer
    (a DQN's ``q_net``, a PPO policy's ``action_net``) as the last dense layer. Its input is the policy's:
    RGB / 255."""
    dense = [m for part in (extractor.hidden, output) for m in part.modules() if isinstance(m, nn.Linear)]
    net = TableINet(n_outputs=dense[-1].out_features)
    net.features.load_state_dict(extractor.features.state_dict())
    for mine, theirs in zip([m for m in net.head if isinstance(m, nn.Linear)], dense, strict=True):
        mine.load_state_dict(theirs.state_dict())
    return net.eval()
