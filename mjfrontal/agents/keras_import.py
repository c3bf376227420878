"""Import the authors' released Keras 2.1.3 HDF5 weights (``final.model``) into :class:`TableINet`."""
from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np
import torch

from .network import TableINet, keras_preprocess
from .weights import check_finite, check_variances, probe

_CONVS = ("conv_layer_1", "conv_layer_2", "conv_layer_3")
_BNS = ("batch_norm_layer_1", "batch_norm_layer_2", "batch_norm_layer_3")
_DENSES = ("regression_fc_1", "rl_fc_1", "rl_fc_2")


class KerasWeightsError(ValueError):
    """A weights file that is not the authors' Table I network."""


def load_keras_weights(path: str | os.PathLike) -> TableINet:
    """A :class:`TableINet` in eval mode carrying the weights of a Keras HDF5 file of the Table I network."""
    path = Path(path)
    if not path.is_file():
        raise KerasWeightsError(f"Keras weights file not found: {path}")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise KerasWeightsError(f"{path}: not an HDF5 file ({exc})") from None
    with f:
        group = f["model_weights"] if "model_weights" in f else f  # full-model saves nest the weights
        net = TableINet()
        conv_layers = [m for m in net.features if isinstance(m, torch.nn.Conv2d)]
        bn_layers = [m for m in net.features if isinstance(m, torch.nn.BatchNorm2d)]
        dense_layers = [m for m in net.head if isinstance(m, torch.nn.Linear)]
        state: dict[torch.nn.Module, dict[str, np.ndarray]] = {}
        for name, conv in zip(_CONVS, conv_layers, strict=True):
            kernel = _weight(group, path, name, "kernel", (*conv.kernel_size, conv.in_channels, conv.out_channels))
            state[conv] = {"weight": kernel.transpose(3, 2, 0, 1), "bias": _weight(group, path, name, "bias",
                                                                                  (conv.out_channels,))}
        for name, bn in zip(_BNS, bn_layers, strict=True):
            n = (bn.num_features,)
            state[bn] = {"weight": _weight(group, path, name, "gamma", n),
                         "bias": _weight(group, path, name, "beta", n),
                         "running_mean": _weight(group, path, name, "moving_mean", n),
                         "running_var": _weight(group, path, name, "moving_variance", n)}
        for name, dense in zip(_DENSES, dense_layers, strict=True):
            kernel = _weight(group, path, name, "kernel", (dense.in_features, dense.out_features))
            state[dense] = {"weight": kernel.T, "bias": _weight(group, path, name, "bias", (dense.out_features,))}
    with torch.no_grad():
        for module, tensors in state.items():
            for attr, value in tensors.items():
                getattr(module, attr).copy_(torch.from_numpy(np.ascontiguousarray(value)))
    probe(net, keras_preprocess, path, KerasWeightsError)
    return net.eval()


def _weight(group: h5py.Group, path: Path, layer: str, weight: str, shape: tuple[int, ...]) -> np.ndarray:
    key = f"{layer}/{layer}/{weight}:0"
    if key not in group:
        raise KerasWeightsError(f"{path}: missing weight '{key}' (expected the Table I network of "
                                "passalis/drone_frontal_rl)")
    value = group[key]
    if not isinstance(value, h5py.Dataset) or value.dtype != np.float32:
        got = value.dtype if isinstance(value, h5py.Dataset) else "a group"
        raise KerasWeightsError(f"{path}: weight '{key}' is {got}, expected float32 (not cast)")
    value = np.asarray(value)
    if value.shape != shape:
        raise KerasWeightsError(f"{path}: weight '{key}' has shape {value.shape}, expected {shape}")
    check_finite({key: value}, path, KerasWeightsError)
    check_variances({key: value}, path, KerasWeightsError)
    return value
