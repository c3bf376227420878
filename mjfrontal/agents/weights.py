"""Our trained Table I networks on disk: a state dict in safetensors, what it is and its input convention in
the metadata. No pickle. Every tensor read from a file passes :func:`check_finite`: a NaN or inf weight
makes a network whose Q-values are all NaN, whose argmax is action 0, so it would act as Stay unnoticed.
A network built from a file passes :func:`check_tensors` (the keys, shapes and dtypes it expects, every tensor
finite, batch norm's variances > 0) and :func:`probe` (finite outputs on a blank and a random frame): every
loader (our safetensors, ``--init-from`` trunks, the authors' HDF5, checkpoints, the ONNX export) uses these."""
from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from ..data.grid import OBS_SHAPE
from ..files import atomic_write
from .network import TableINet


class WeightsError(ValueError):
    """A weights file that is not the mjfrontal network it should be."""


# a file's input convention -> (N, 64, 64, 3) RGB uint8 frames to the network's input (qnet, rates, pose)
INPUTS: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "rgb01": lambda x: x.permute(0, 3, 1, 2).to(torch.float32) / 255.0,
    "rgb-centred": lambda x: x.permute(0, 3, 1, 2).to(torch.float32) / 255.0 - 0.5,
}


def check_finite(tensors: Mapping[str, torch.Tensor | np.ndarray], path: str | os.PathLike,
                 error: type[ValueError] = WeightsError) -> None:
    """Raise ``error`` naming ``path`` and the first tensor holding a NaN or an infinity. Integer and bool
    tensors (batch norm's step counter) cannot; numpy arrays may be of ml_dtypes' bfloat16 and the like."""
    for name, value in tensors.items():
        if isinstance(value, torch.Tensor):
            if not value.is_floating_point():
                continue
            finite, nan = torch.isfinite(value), torch.isnan(value)
        else:
            value = np.asarray(value)
            if value.dtype.kind in "biu":
                continue
            finite, nan = np.isfinite(value), np.isnan(value)
        if not bool(finite.all()):
            n_nan, n_bad = int(nan.sum()), int((~finite).sum())
            raise error(f"{path}: tensor {name!r} holds {n_nan} NaN and {n_bad - n_nan} infinite value(s) of "
                        f"{int(np.prod(value.shape))}; refusing weights that are not all finite")


# the names batch norm's running variance goes by: ours (torch) and the authors' Keras HDF5 files
_VARIANCES = ("running_var", "moving_variance")


def _listing(names, most: int = 4) -> str:
    names = [repr(n) for n in names]
    return ", ".join(names[:most]) + (f" and {len(names) - most} more" if len(names) > most else "")


def check_variances(tensors: Mapping[str, torch.Tensor | np.ndarray], path: str | os.PathLike,
                    error: type[ValueError] = WeightsError) -> None:
    """Raise ``error`` naming ``path`` and the first batch norm variance that is not > 0: a finite but
    impossible one (-1) makes sqrt(var + eps) NaN, and the network's outputs with it."""
    for name, value in tensors.items():
        if not any(v in name for v in _VARIANCES):
            continue
        value = value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else np.asarray(value)
        bad = ~(value > 0)
        if bad.any():
            raise error(f"{path}: tensor {name!r} holds {int(bad.sum())} batch norm variance(s) <= 0 of "
                        f"{value.size} (smallest {value.min()}); a variance must be > 0")


def check_tensors(tensors: Mapping[str, torch.Tensor], expected: Mapping[str, torch.Tensor],
                  path: str | os.PathLike, error: type[ValueError] = WeightsError, what: str = "the network") -> None:
    """Refuse ``tensors`` (read from ``path``) unless they have exactly ``expected``'s keys, and each its shape
    and dtype (no silent cast: an int32 weight is refused, not converted), every one finite and every batch
    norm variance > 0. The error names ``path`` and the key."""
    missing = [k for k in expected if k not in tensors]
    if missing:
        raise error(f"{path}: missing tensor(s) {_listing(missing)} of {what}")
    unexpected = [k for k in tensors if k not in expected]
    if unexpected:
        raise error(f"{path}: unexpected tensor(s) {_listing(unexpected)}, not part of {what}")
    for name, ref in expected.items():
        value = tensors[name]
        if tuple(value.shape) != tuple(ref.shape):
            raise error(f"{path}: tensor {name!r} has shape {tuple(value.shape)}, {what} expects {tuple(ref.shape)}")
        if value.dtype != ref.dtype:
            raise error(f"{path}: tensor {name!r} is {value.dtype}, {what} expects {ref.dtype} (not cast)")
    check_finite(tensors, path, error)
    check_variances(tensors, path, error)


def probe(net: torch.nn.Module, preprocess: Callable[[torch.Tensor], torch.Tensor], path: str | os.PathLike,
          error: type[ValueError] = WeightsError) -> None:
    """Run ``net`` (in eval mode; its mode is restored) on a blank and a random 64x64 RGB frame through
    ``preprocess``; raise ``error`` naming ``path``, the frame and the first layer whose output is not finite
    (finite weights can still overflow)."""
    frames = torch.zeros(2, *OBS_SHAPE, dtype=torch.uint8)
    frames[1] = torch.randint(0, 256, OBS_SHAPE, dtype=torch.uint8, generator=torch.Generator().manual_seed(0))
    first: list[str] = []

    def hook(module, args, output, name):
        if not first and isinstance(output, torch.Tensor) and not bool(torch.isfinite(output).all()):
            first.append(name)

    leaves = [(n, m) for n, m in net.named_modules() if n and not list(m.children())]
    handles = [m.register_forward_hook(lambda m, a, o, n=n: hook(m, a, o, n)) for n, m in leaves]
    training = net.training
    try:
        net.eval()
        with torch.no_grad():
            out = net(preprocess(frames))
    finally:
        net.train(training)
        for h in handles:
            h.remove()
    finite = torch.isfinite(out.reshape(len(frames), -1)).all(dim=1)
    if not bool(finite.all()):
        frame = "a blank" if not bool(finite[0]) else "a random"
        layer = f"; first at layer {first[0]!r} (tensors {first[0]}.*)" if first else ""
        raise error(f"{path}: the network's outputs are not finite on {frame} frame{layer}; refusing weights "
                    "that overflow")


def load_tensors(path: str | os.PathLike, error: type[ValueError] = WeightsError) -> dict[str, torch.Tensor]:
    """Every tensor of the safetensors file at ``path``, checked finite; ``error`` for an unreadable file or
    a non-finite tensor."""
    try:
        tensors = load_file(str(path))
    except (SafetensorError, OSError) as exc:
        raise error(f"{path}: corrupted safetensors file ({exc})") from exc
    check_finite(tensors, path, error)
    return tensors


def save_table_i(net: TableINet, path: str | os.PathLike, fmt: str, input: str, **metadata) -> Path:
    """Write ``net``'s state dict atomically, with its format and input convention in the metadata."""
    path = Path(path)
    tensors = {k: v.detach().contiguous().clone() for k, v in net.state_dict().items()}
    with atomic_write(path) as tmp:
        save_file(tensors, str(tmp), metadata={"format": fmt, "input": input, "layout": "NCHW",
                                               **{k: str(v) for k, v in metadata.items()}})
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


def load_table_i(path: str | os.PathLike, fmt: str, input: str, n_outputs: int, what: str) -> TableINet:
    """The TableINet (eval mode) stored at ``path``, after checking that its metadata says ``fmt``/``input``."""
    path = Path(path)
    meta = read_metadata(path)
    if meta.get("format") != fmt or meta.get("input") != input:
        raise WeightsError(f"{path}: not a {what} (metadata format={meta.get('format')!r}, "
                           f"input={meta.get('input')!r}; expected {fmt!r}, {input!r})")
    state = load_tensors(path)
    net = TableINet(n_outputs)
    check_tensors(state, net.state_dict(), path, what=f"the Table I network of {n_outputs} outputs")
    net.load_state_dict(state)
    probe(net, INPUTS[input], path)
    return net.eval()
