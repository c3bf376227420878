"""Export an agent's Q-network to ONNX, its preprocessing included, so the drone feeds raw camera frames:
input (1, 64, 64, 3) uint8 RGB, output (1, 5) Q-values. Needs the ``deploy`` extra (onnx, onnxruntime)."""
from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import torch

from ..agents.policies import QNetworkAgent


class _Deployed(torch.nn.Module):
    def __init__(self, agent: QNetworkAgent):
        super().__init__()
        self.net, self.preprocess = agent.net, agent.preprocess

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(self.preprocess(obs))


def export_onnx(agent: QNetworkAgent, path: str | os.PathLike) -> Path:
    """Write ``agent`` (network + preprocessing, eval mode) as an ONNX graph; written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    example = torch.zeros(1, 64, 64, 3, dtype=torch.uint8)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)  # the mean vector is a constant: as intended
        # the TorchScript exporter on purpose: the torch.export one needs onnxscript, and this net is static
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(_Deployed(agent).eval(), (example,), str(tmp), input_names=["obs"],
                          output_names=["q_values"], dynamo=False, opset_version=17)
    os.replace(tmp, path)
    return path


class OnnxAgent:
    """Greedy on an exported Q-network, run by onnxruntime on one CPU thread (as on a drone's companion board)."""

    def __init__(self, path: str | os.PathLike, name: str | None = None, threads: int = 1):
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = opts.inter_op_num_threads = threads
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        try:
            self.session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own types for missing or malformed files
            raise ValueError(f"{path}: not a loadable ONNX model ({exc})") from None
        self.name = name or f"onnx:{Path(path).name}"

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        return self.session.run(None, {"obs": np.ascontiguousarray(obs, dtype=np.uint8)[None]})[0][0]

    def act(self, obs: np.ndarray, info: dict) -> int:
        return int(np.argmax(self.q_values(obs)))
