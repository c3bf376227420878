"""Q-network ensembles: greedy on the mean Q-value of several trained Q-networks (members), one file.

The members' Q-values are averaged before the argmax, so an ensemble acts as one Q-network does
(:class:`~mjfrontal.agents.policies.QNetworkAgent`). On disk it is one safetensors file: each member's state
dict under ``member<i>.``, the member count, format and input convention in the metadata. No pickle.
A file whose metadata says ``mirror=true`` loads as the ensemble's mirror average
(:class:`~mjfrontal.agents.mirror.MirrorAverage`, rule 24-9).
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import torch
from safetensors.torch import save_file

from ..files import atomic_write
from .mirror import MirrorAverage
from .network import TableINet
from .policies import QNetworkAgent
from .qnet import FORMAT as QNET_FORMAT
from .qnet import INPUT, rgb01_preprocess, save_qnet
from .weights import WeightsError, check_tensors, load_table_i, load_tensors, probe, read_metadata

FORMAT = "mjfrontal-qnet-ensemble-v1"


class QEnsemble(torch.nn.Module):
    """The mean of its members' outputs: (N, ...) -> (N, n_outputs)."""

    def __init__(self, members: Sequence[torch.nn.Module]):
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"an ensemble needs at least 2 members, got {len(members)}")
        self.members = torch.nn.ModuleList(members)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.stack([m(x) for m in self.members]).mean(0)


def save_qnet_ensemble(members: Sequence[TableINet], path: str | os.PathLike, mirror: bool = False,
                       **metadata) -> Path:
    """Write ``members`` (Q-networks) as one ensemble file, atomically; ``mirror``: it loads as their mirror
    average."""
    QEnsemble(members)  # the member count is checked before anything is written
    path = Path(path)
    tensors = {f"member{i}.{k}": v.detach().contiguous().clone()
               for i, net in enumerate(members) for k, v in net.state_dict().items()}
    with atomic_write(path) as tmp:
        save_file(tensors, str(tmp), metadata={"format": FORMAT, "input": INPUT, "layout": "NCHW",
                                               "members": str(len(members)), **({"mirror": "true"} if mirror else {}),
                                               **{k: str(v) for k, v in metadata.items()}})
    return path


def save_q_network(net: torch.nn.Module, path: str | os.PathLike, **metadata) -> Path:
    """Write a Q-network agent's network (:attr:`QNetworkAgent.net`: one Q-network, an ensemble, or an ensemble's
    mirror average) atomically, in the file format that loads it back as the same network."""
    mirror = isinstance(net, MirrorAverage)
    inner = net.net if isinstance(net, MirrorAverage) else net
    members = [m for m in inner.members if isinstance(m, TableINet)] if isinstance(inner, QEnsemble) else []
    if isinstance(inner, QEnsemble) and len(members) == len(inner.members):
        return save_qnet_ensemble(members, path, mirror, **metadata)
    if isinstance(inner, TableINet) and not mirror:
        return save_qnet(inner, path, **metadata)
    raise TypeError(f"{path}: cannot write a {type(net).__name__}; expected a Table I Q-network, an ensemble of "
                    "them, or an ensemble's mirror average")


def ensemble_qnets(paths: Sequence[str | os.PathLike], out: str | os.PathLike, mirror: bool = False,
                   **metadata) -> Path:
    """The ensemble of the Q-network files ``paths`` (``best.safetensors`` of runs), written to ``out`` with
    ``metadata`` (default: the files' paths as ``sources``); ``mirror``: it loads as their mirror average.
    Every file is read and checked before ``out`` is written."""
    if len(paths) < 2:
        raise ValueError(f"an ensemble needs at least 2 Q-network files, got {len(paths)}")
    nets = [load_table_i(p, QNET_FORMAT, INPUT, n_outputs=5, what="mjfrontal Q-network") for p in paths]
    return save_qnet_ensemble(nets, out, mirror,
                              **(metadata or {"sources": ",".join(str(p) for p in paths)}))


def load_qnet_ensemble(path: str | os.PathLike, name: str | None = None) -> QNetworkAgent:
    """A greedy agent on the mean Q-value of the ensemble file's members."""
    path = Path(path)
    meta = read_metadata(path)
    if meta.get("format") != FORMAT or meta.get("input") != INPUT:
        raise WeightsError(f"{path}: not a mjfrontal Q-network ensemble (metadata format={meta.get('format')!r}, "
                           f"input={meta.get('input')!r}; expected {FORMAT!r}, {INPUT!r})")
    count, mirror = meta.get("members", ""), meta.get("mirror", "false")
    if not count.isdigit() or int(count) < 2:
        raise WeightsError(f"{path}: metadata members={count!r}, expected a member count of at least 2")
    if mirror not in ("true", "false"):
        raise WeightsError(f"{path}: metadata mirror={mirror!r}, expected 'true' or 'false'")
    tensors = load_tensors(path)
    members = [TableINet(5) for _ in range(int(count))]
    expected = {f"member{i}.{k}": v for i, net in enumerate(members) for k, v in net.state_dict().items()}
    check_tensors(tensors, expected, path, what=f"an ensemble of {count} Table I networks of 5 outputs")
    for i, net in enumerate(members):
        prefix = f"member{i}."
        net.load_state_dict({k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)})
    ensemble: torch.nn.Module = QEnsemble(members)
    if mirror == "true":
        ensemble = MirrorAverage(ensemble)
    probe(ensemble.eval(), rgb01_preprocess, path)
    return QNetworkAgent(ensemble, rgb01_preprocess, name=name or f"D-RL ensemble {path.name}")
