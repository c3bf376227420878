"""Starting an agent's Table I trunk (its convolutions and 128-64 dense layers) from another network we trained:
a DQN, a pose regressor or a continuous agent, as PPO's ``init_from`` and DQN's ``init_from`` do."""
from __future__ import annotations

import os

import torch

from . import pose, qnet, rates
from .weights import WeightsError, load_tensors, read_metadata

# format -> the constant its input convention subtracts from RGB / 255, the agents' own input
TRUNK_FORMATS = {qnet.FORMAT: 0.0, rates.FORMAT: 0.0, pose.FORMAT: 0.5}


def trunk_tensors(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """The tensors of a trained Table I network file, as a network fed RGB / 255 would hold them.

    A pose regressor is fed RGB / 255 - 0.5: that offset is folded into its first conv's bias, so the trunk
    computes the same function on the agents' input. One of TRUNK_FORMATS, every tensor finite."""
    fmt = read_metadata(path).get("format")
    if fmt not in TRUNK_FORMATS:
        raise WeightsError(f"{path}: cannot start a trunk from format {fmt!r} "
                           f"(expected one of {sorted(TRUNK_FORMATS)})")
    state = load_tensors(path)
    offset = TRUNK_FORMATS[fmt]
    if offset:
        weight = state["features.0.weight"]
        state["features.0.bias"] = state["features.0.bias"] - offset * weight.sum(dim=(1, 2, 3))
    return state


def load_trunk(extractor, path: str | os.PathLike) -> None:
    """Copy the convolutions and hidden dense layers of the network file at ``path`` into ``extractor``
    (a TableIExtractor: ``.features`` and ``.hidden``)."""
    state = trunk_tensors(path)
    extractor.features.load_state_dict({k[len("features."):]: v for k, v in state.items() if k.startswith("features.")})
    extractor.hidden.load_state_dict({k[len("head."):]: v for k, v in state.items()
                                      if k.startswith(("head.0.", "head.2."))})
