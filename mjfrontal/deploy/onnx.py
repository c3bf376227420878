"""Export an agent's Q-network to ONNX, its preprocessing included, so the drone feeds raw camera frames:
input (1, 64, 64, 3) uint8 RGB, output (1, 5) Q-values. Needs the ``deploy`` extra (onnx, onnxruntime)."""
from __future__ import annotations

import copy
import os
import warnings
from pathlib import Path

import numpy as np
import torch

from ..agents.network import TableINet
from ..agents.policies import QNetworkAgent
from ..agents.weights import check_finite, probe
from ..data.grid import OBS_SHAPE
from ..extras import require
from ..files import atomic_write


class _Deployed(torch.nn.Module):
    """Raw frames in, Q-values out. The preprocessing (the authors' BGR flip and mean, or our / 255) is a
    per-pixel affine map of the colour channels, so it is folded into the first convolution (valid padding:
    every tap sees a real pixel), exactly up to float rounding; it leaves only a cast and a transpose in front
    of the network, where onnxruntime otherwise spent half of a frame's time. An ensemble
    (:class:`~mjfrontal.agents.ensemble.QEnsemble`) has it folded into each member's first convolution."""

    def __init__(self, agent: QNetworkAgent):
        super().__init__()
        self.net = copy.deepcopy(agent.net).eval()
        # the first convolution of the network, or of each member of an ensemble (mirrored or not)
        convs = [net.features[0] for net in self.net.modules() if isinstance(net, TableINet)]
        a, d = _channel_affine(agent.preprocess)
        if a is None or any(conv.padding != (0, 0) for conv in convs):
            self.net, self.preprocess = agent.net, agent.preprocess  # not foldable: keep it as it is
            return
        with torch.no_grad():
            for conv in convs:
                w = conv.weight.double()
                conv.bias.copy_(conv.bias.double() + torch.einsum("ocij,c->o", w, d))
                conv.weight.copy_(torch.einsum("ocij,ck->okij", w, a))
        self.preprocess = _to_nchw_float

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(self.preprocess(obs))


def _to_nchw_float(obs: torch.Tensor) -> torch.Tensor:
    return obs.permute(0, 3, 1, 2).to(torch.float32)


def _channel_affine(preprocess) -> tuple[torch.Tensor | None, torch.Tensor | None]:
    """(A, d) with preprocess(x)[c] = sum_k A[c, k] x[k] + d[c] at every pixel, or (None, None) when the
    preprocessing is not such a map (checked on random frames)."""
    with torch.no_grad():
        def apply(x):
            return preprocess(x).double()

        zero = torch.zeros(1, 2, 2, 3, dtype=torch.uint8)
        d = apply(zero)[0, :, 0, 0]
        cols = []
        for k in range(3):
            unit = zero.clone()
            unit[..., k] = 1
            cols.append(apply(unit)[0, :, 0, 0] - d)
        a = torch.stack(cols, dim=1)
        x = torch.randint(0, 256, (2, 8, 8, 3), dtype=torch.uint8, generator=torch.Generator().manual_seed(0))
        expected = torch.einsum("ck,nhwk->nchw", a, x.double()) + d[None, :, None, None]
        if apply(x).shape != expected.shape or not torch.allclose(apply(x), expected, atol=1e-6):
            return None, None
    return a, d


def export_onnx(agent: QNetworkAgent, path: str | os.PathLike) -> Path:
    """Write ``agent`` (network + preprocessing, eval mode) as an ONNX graph; written atomically."""
    require("onnx", "deploy", "the ONNX export")  # torch's exporter writes through it
    path = Path(path)
    probe(agent.net, agent.preprocess, agent.name, ValueError)  # (its loader probed it too: an agent built in code)
    example = torch.zeros(1, *OBS_SHAPE, dtype=torch.uint8)
    with atomic_write(path) as tmp, torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)  # the mean vector is a constant: as intended
        # the TorchScript exporter on purpose: the torch.export one needs onnxscript, and this net is static
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(_Deployed(agent).eval(), (example,), str(tmp), input_names=["obs"],
                          output_names=["q_values"], dynamo=False, opset_version=17)
    return path


def check_initializers(path: str | os.PathLike) -> None:
    """Refuse an ONNX file whose weights (initializers, and Constant nodes' tensors) hold a NaN or an
    infinity, naming the tensor: onnxruntime would run it, and its all-NaN Q-values pick action 0 (Stay)."""
    onnx = require("onnx", "deploy", "an ONNX agent")
    from onnx import numpy_helper

    try:
        model = onnx.load(str(path))
    except Exception as exc:  # protobuf's DecodeError and friends for a file that is not a model
        raise ValueError(f"{path}: not a loadable ONNX model ({exc})") from None
    tensors = {f"initializer {t.name}": t for t in model.graph.initializer}
    tensors |= {f"Constant {node.name or node.output[0]}": a.t for node in model.graph.node
                if node.op_type == "Constant" for a in node.attribute if a.name == "value"}
    check_finite({name: numpy_helper.to_array(t) for name, t in tensors.items()}, path, ValueError)


class OnnxAgent:
    """Greedy on an exported Q-network, run by onnxruntime on one CPU thread (as on a drone's companion board).
    Needs the ``deploy`` extra (onnx and onnxruntime): without it, a :class:`~mjfrontal.extras.MissingExtraError`
    names it."""

    def __init__(self, path: str | os.PathLike, name: str | None = None, threads: int = 1):
        ort = require("onnxruntime", "deploy", "an ONNX agent")
        if not Path(path).is_file():
            raise FileNotFoundError(f"no ONNX model at {path}")
        check_initializers(path)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = opts.inter_op_num_threads = threads
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own types for missing or malformed files
            raise ValueError(f"{path}: not a loadable ONNX model ({exc})") from None
        self.name = name or f"onnx:{Path(path).name}"
        self._probe(path)

    def _probe(self, path) -> None:
        """Refuse a model whose Q-values are not finite on a blank or a random frame (finite initializers can
        still overflow), as the other loaders do."""
        rng = np.random.default_rng(0)
        for frame, obs in (("a blank", np.zeros(OBS_SHAPE, np.uint8)),
                           ("a random", rng.integers(0, 256, OBS_SHAPE, dtype=np.uint8))):
            try:
                q = np.asarray(self.q_values(obs))
            except Exception as exc:  # onnxruntime's own types: a graph whose input is not (1, 64, 64, 3) uint8
                raise ValueError(f"{path}: does not run on a (1, 64, 64, 3) uint8 frame ({exc})") from None
            if not np.isfinite(q).all():
                raise ValueError(f"{path}: the network's outputs are not finite on {frame} frame; refusing "
                                 "weights that overflow")

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        return self.session.run(None, {"obs": np.ascontiguousarray(obs, dtype=np.uint8)[None]})[0][0]

    def act(self, obs: np.ndarray, info: dict) -> int:
        return int(np.argmax(self.q_values(obs)))
