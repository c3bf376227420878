"""Trained Q-network weights for evaluation: a TableINet state dict in safetensors, its input convention in
the metadata. No pickle."""
from __future__ import annotations

import os
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from ..agents.network import TableINet
from ..agents.policies import QNetworkAgent

FORMAT = "mjfrontal-qnet-v1"
INPUT = "rgb01"  # (N, 3, 64, 64) float: RGB / 255, channels first


class WeightsError(ValueError):
    """A weights file that is not a mjfrontal Q-network."""


def rgb01_preprocess(obs_rgb: torch.Tensor) -> torch.Tensor:
    """(N, 64, 64, 3) RGB uint8 observations -> (N, 3, 64, 64) float RGB / 255, the trained network's input."""
    return obs_rgb.permute(0, 3, 1, 2).to(torch.float32) / 255.0


def save_qnet(net: TableINet, path: str | os.PathLike, **metadata: str) -> Path:
    """Write ``net``'s state dict atomically, with the format and input convention in the metadata."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().contiguous().clone() for k, v in net.state_dict().items()}
    tmp = path.with_name(f".{path.name}.tmp")
    save_file(tensors, str(tmp), metadata={"format": FORMAT, "input": INPUT, "layout": "NCHW",
                                           **{k: str(v) for k, v in metadata.items()}})
    os.replace(tmp, path)
    return path


def read_metadata(path: str | os.PathLike) -> dict[str, str]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no weights file at {path}")
    try:
        with safe_open(str(path), "pt") as f:
            return dict(f.metadata() or {})
    except (SafetensorError, OSError) as exc:
        raise WeightsError(f"{path}: not a readable safetensors file ({exc})") from exc


def load_table_i(path: str | os.PathLike) -> TableINet:
    """The TableINet (eval mode) stored at ``path``, after checking its metadata."""
    path = Path(path)
    meta = read_metadata(path)
    if meta.get("format") != FORMAT or meta.get("input") != INPUT:
        raise WeightsError(f"{path}: not a mjfrontal Q-network (metadata format={meta.get('format')!r}, "
                           f"input={meta.get('input')!r}; expected {FORMAT!r}, {INPUT!r})")
    try:
        state = load_file(str(path))
    except (SafetensorError, OSError) as exc:
        raise WeightsError(f"{path}: corrupted safetensors file ({exc})") from exc
    net = TableINet()
    try:
        net.load_state_dict(state)
    except RuntimeError as exc:
        raise WeightsError(f"{path}: tensors do not match the Table I network ({exc})") from exc
    return net.eval()


def load_qnet(path: str | os.PathLike, name: str | None = None) -> QNetworkAgent:
    """A greedy agent on the trained weights at ``path`` (a ``step_*.safetensors`` or ``best.safetensors``)."""
    return QNetworkAgent(load_table_i(path), rgb01_preprocess, name=name or f"D-RL {Path(path).name}")
