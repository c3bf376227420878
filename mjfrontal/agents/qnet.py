"""Trained Q-network weights for evaluation: a TableINet state dict in safetensors, its input convention in
the metadata. No pickle. (The siblings: rates.py for the continuous-control agents, pose.py for the pose
regressor.)"""
from __future__ import annotations

import os
from pathlib import Path

import torch

from .network import TableINet
from .policies import QNetworkAgent
from .weights import load_table_i, save_table_i

FORMAT = "mjfrontal-qnet-v1"
INPUT = "rgb01"  # (N, 3, 64, 64) float: RGB / 255, channels first


def rgb01_preprocess(obs_rgb: torch.Tensor) -> torch.Tensor:
    """(N, 64, 64, 3) RGB uint8 observations -> (N, 3, 64, 64) float RGB / 255, the trained network's input."""
    return obs_rgb.permute(0, 3, 1, 2).to(torch.float32) / 255.0


def save_qnet(net: TableINet, path: str | os.PathLike, **metadata) -> Path:
    """Write a Q-network atomically, with the format and input convention in the metadata."""
    return save_table_i(net, path, FORMAT, INPUT, **metadata)


def load_qnet(path: str | os.PathLike, name: str | None = None) -> QNetworkAgent:
    """A greedy agent on the trained weights at ``path`` (a ``step_*.safetensors`` or ``best.safetensors``)."""
    net = load_table_i(path, FORMAT, INPUT, n_outputs=5, what="mjfrontal Q-network")
    return QNetworkAgent(net, rgb01_preprocess, name=name or f"D-RL {Path(path).name}")


def average_qnets(paths: list[str | os.PathLike]) -> TableINet:
    """The uniform average of these Q-networks' weights (summed in float64; integer buffers from the last)."""
    nets = [load_table_i(p, FORMAT, INPUT, n_outputs=5, what="mjfrontal Q-network") for p in paths]
    states = [n.state_dict() for n in nets]
    average = {k: torch.stack([s[k].double() for s in states]).mean(0).to(v.dtype) if v.is_floating_point() else v
               for k, v in states[-1].items()}
    nets[-1].load_state_dict(average)
    return nets[-1]
