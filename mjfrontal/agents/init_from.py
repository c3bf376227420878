"""Starting an agent's Table I trunk (its convolutions and 128-64 dense layers) from another network we trained:
a DQN, a pose regressor or a continuous agent, as PPO's ``init_from`` and DQN's ``init_from`` do."""
from __future__ import annotations

import os

import torch

from . import pose, qnet, rates
from .weights import WeightsError, load_table_i, read_metadata

# format -> the constant its input convention subtracts from RGB / 255, the agents' own input
TRUNK_FORMATS = {qnet.FORMAT: 0.0, rates.FORMAT: 0.0, pose.FORMAT: 0.5}
# format -> (its input convention, its outputs, what it is), for the checks of load_table_i
_NETWORKS = {qnet.FORMAT: (qnet.INPUT, 5, "mjfrontal Q-network"),
             rates.FORMAT: (rates.INPUT, 2, "mjfrontal continuous-control network"),
             pose.FORMAT: (pose.INPUT, 2, "mjfrontal pose regressor")}


def trunk_tensors(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """The tensors of a trained Table I network file, as a network fed RGB / 255 would hold them.

    A pose regressor is fed RGB / 255 - 0.5: that offset is folded into its first conv's bias, so the trunk
    computes the same function on the agents' input. One of TRUNK_FORMATS, checked as every loaded network
    is (:func:`~mjfrontal.agents.weights.load_table_i`: keys, shapes, dtypes, finite, variances, a probe)."""
    fmt = read_metadata(path).get("format")
    if fmt not in TRUNK_FORMATS:
        raise WeightsError(f"{path}: cannot start a trunk from format {fmt!r} "
                           f"(expected one of {sorted(TRUNK_FORMATS)})")
    with torch.random.fork_rng(devices=[]):  # the checks build a network: its initial weights draw from torch's
        net = load_table_i(path, fmt, *_NETWORKS[fmt])  # RNG, which the run (seeded before load_trunk) must keep
    state = {k: v.clone() for k, v in net.state_dict().items()}
    offset = TRUNK_FORMATS[fmt]
    if offset:
        weight = state["features.0.weight"]
        state["features.0.bias"] = state["features.0.bias"] - offset * weight.sum(dim=(1, 2, 3))
    return state


def load_trunk(extractor, path: str | os.PathLike) -> None:
    """Copy the convolutions and hidden dense layers of the network file at ``path`` into ``extractor``
    (a TableIExtractor: ``.features`` and ``.hidden``)."""
    state = trunk_tensors(path)
    try:
        extractor.features.load_state_dict({k[len("features."):]: v for k, v in state.items()
                                            if k.startswith("features.")})
        extractor.hidden.load_state_dict({k[len("head."):]: v for k, v in state.items()
                                          if k.startswith(("head.0.", "head.2."))})
    except RuntimeError as exc:
        raise WeightsError(f"{path}: its trunk does not fit the agent's network ({exc})") from exc
