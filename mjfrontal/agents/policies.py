"""Agents for the discrete env: act(obs, info) -> action index."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from ..data import PANS, TILTS
from ..data.grid import check_target
from ..envs.frontal_shot import ACTIONS
from ..envs.motion import relative_pose
from ..envs.reward import frontal_error
from .keras_import import load_keras_weights
from .network import keras_preprocess


class Agent(Protocol):
    name: str

    def act(self, obs: np.ndarray, info: dict) -> int | np.ndarray: ...  # a discrete action or a rate vector


class StayAgent:
    """Never moves: the paper's "Stay" baseline (``continuous``: zero rates, for the continuous env)."""

    name = "stay"

    def __init__(self, continuous: bool = False):
        self.continuous = continuous

    def act(self, obs: np.ndarray, info: dict):
        return np.zeros(2, np.float32) if self.continuous else 0


class OracleAgent:
    """Reads the true pose and takes the move that lowers the error most: the shortest path, the limit.
    With a moving head it judges the moves against the head's pose now (its next turn is unknown)."""

    name = "oracle"

    def __init__(self, target: tuple[float, float] = (0.0, 0.0)):
        self.target = check_target(target)

    def act(self, obs: np.ndarray, info: dict) -> int:
        ti, pi = TILTS.index(int(info["drone_tilt"])), PANS.index(int(info["drone_pan"]))
        head = info["head_tilt"], info["head_pan"]
        best, best_error = 0, frontal_error(info["tilt"], info["pan"], self.target)
        for action, (_, d_tilt, d_pan) in enumerate(ACTIONS):
            t = TILTS[min(max(ti + d_tilt, 0), len(TILTS) - 1)]
            p = PANS[min(max(pi + d_pan, 0), len(PANS) - 1)]
            error = frontal_error(*relative_pose(t, p, *head), self.target)
            if error < best_error:
                best, best_error = action, error
        return best


class QNetworkAgent:
    """Greedy on a Q-network: argmax over its outputs for the preprocessed observation."""

    def __init__(self, net: torch.nn.Module, preprocess: Callable[[torch.Tensor], torch.Tensor], name: str):
        self.net, self.preprocess, self.name = net.eval(), preprocess, name

    @torch.inference_mode()
    def q_values(self, obs: np.ndarray) -> np.ndarray:
        batch = torch.tensor(obs).unsqueeze(0)
        return self.net(self.preprocess(batch))[0].numpy()

    def act(self, obs: np.ndarray, info: dict) -> int:
        return int(np.argmax(self.q_values(obs)))


def keras_agent(path: str) -> QNetworkAgent:
    """The authors' released agent: their weights behind their input preprocessing (BGR, minus the mean)."""
    return QNetworkAgent(load_keras_weights(path), keras_preprocess, name=f"D-RL keras:{Path(path).name}")
