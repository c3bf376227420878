"""``make_agent``: an agent from a CLI spec, its loader found in a table keyed by the weights' format.

The formats of this package (the Q-network, the pose regressor, the continuous-control network) are in the
table from the start; a layer above adds its own with :func:`register_format` or :func:`register_suffix`
(``mjfrontal.deploy`` registers ``.onnx`` when imported), so agents/ never imports upwards.
"""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..data.grid import check_target
from . import ensemble, pose, qnet, rates
from .policies import Agent, OracleAgent, StayAgent, keras_agent
from .weights import read_metadata

Loader = Callable[[str, tuple[float, float]], Agent]  # (path, target) -> agent

_FORMATS: dict[str, Loader] = {}  # a .safetensors file's metadata "format" -> its loader
_SUFFIXES: dict[str, Loader] = {}  # another file suffix (".onnx") -> its loader


def register_format(fmt: str, loader: Loader) -> None:
    """Load ``.safetensors`` files whose metadata ``format`` is ``fmt`` with ``loader(path, target)``."""
    _FORMATS[fmt] = loader


def register_suffix(suffix: str, loader: Loader) -> None:
    """Load files ending in ``suffix`` (e.g. ``".onnx"``) with ``loader(path, target)``."""
    if not suffix.startswith(".") or suffix == ".safetensors":
        raise ValueError(f"suffix must start with '.' and not be '.safetensors', got {suffix!r}")
    _SUFFIXES[suffix] = loader


register_format(qnet.FORMAT, lambda path, target: qnet.load_qnet(path))
register_format(ensemble.FORMAT, lambda path, target: ensemble.load_qnet_ensemble(path))
register_format(pose.FORMAT, lambda path, target: pose.PoseControllerAgent(
    pose.load_pose_net(path), name=f"pose regressor:{Path(path).name}", target=target))
register_format(rates.FORMAT, lambda path, target: rates.load_rate_agent(path))


def _listing(names) -> str:
    names = [repr(n) for n in names]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def make_agent(spec: str, target: tuple[float, float] = (0.0, 0.0)) -> Agent:
    """An agent from a CLI spec (``target``: the shot it aims at, for the agents that take one: the oracle and
    the pose-regressor controller): ``stay``, ``oracle``, ``keras:PATH`` (the authors' HDF5 weights) or the PATH of
    a ``.safetensors`` file we trained (a DQN from training/train_dqn.py, a pose regressor from
    training/train_pose_regressor.py or a continuous-control agent from training/train_continuous.py; its
    metadata says which; the last one has ``continuous = True``), or an exported ``.onnx`` Q-network (once
    ``mjfrontal.deploy`` is imported: the CLI does).
    ``target`` is checked whatever the agent (see :func:`~mjfrontal.data.grid.check_target`)."""
    target = check_target(target)
    if spec == "stay":
        return StayAgent()
    if spec == "oracle":
        return OracleAgent(target)
    if spec.startswith("keras:"):
        return keras_agent(spec.removeprefix("keras:"))
    if spec.endswith(".safetensors"):
        kind = read_metadata(spec).get("format")
        if kind not in _FORMATS:
            raise ValueError(f"{spec}: unknown weights format {kind!r} (expected {_listing(_FORMATS)})")
        return _FORMATS[kind](spec, target)
    for suffix, loader in _SUFFIXES.items():
        if spec.endswith(suffix):
            return loader(spec, target)
    if spec.endswith(".onnx"):
        raise ValueError(f"{spec}: an ONNX agent loads through mjfrontal.deploy (the deploy extra): import "
                         "mjfrontal.deploy first, or load it with mjfrontal.deploy.OnnxAgent")
    raise ValueError(f"unknown agent {spec!r}: expected 'stay', 'oracle', 'keras:PATH', PATH.safetensors or "
                     "PATH.onnx")
