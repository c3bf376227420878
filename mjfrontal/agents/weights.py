"""Our trained Table I networks on disk: a state dict in safetensors, what it is and its input convention in
the metadata. No pickle."""
from __future__ import annotations

import os
from pathlib import Path

from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from .network import TableINet


class WeightsError(ValueError):
    """A weights file that is not the mjfrontal network it should be."""


def save_table_i(net: TableINet, path: str | os.PathLike, fmt: str, input: str, **metadata) -> Path:
    """Write ``net``'s state dict atomically, with its format and input convention in the metadata."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().contiguous().clone() for k, v in net.state_dict().items()}
    tmp = path.with_name(f".{path.name}.tmp")
    save_file(tensors, str(tmp), metadata={"format": fmt, "input": input, "layout": "NCHW",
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


def load_table_i(path: str | os.PathLike, fmt: str, input: str, n_outputs: int, what: str) -> TableINet:
    """The TableINet (eval mode) stored at ``path``, after checking that its metadata says ``fmt``/``input``."""
    path = Path(path)
    meta = read_metadata(path)
    if meta.get("format") != fmt or meta.get("input") != input:
        raise WeightsError(f"{path}: not a {what} (metadata format={meta.get('format')!r}, "
                           f"input={meta.get('input')!r}; expected {fmt!r}, {input!r})")
    try:
        state = load_file(str(path))
    except (SafetensorError, OSError) as exc:
        raise WeightsError(f"{path}: corrupted safetensors file ({exc})") from exc
    net = TableINet(n_outputs)
    try:
        net.load_state_dict(state)
    except RuntimeError as exc:
        raise WeightsError(f"{path}: tensors do not match the Table I network ({exc})") from exc
    return net.eval()
