"""On-drone deployment: a Q-network with its input preprocessing, exported to ONNX and run by onnxruntime."""
from ..agents.registry import register_suffix
from .onnx import OnnxAgent, export_onnx

register_suffix(".onnx", lambda path, target: OnnxAgent(path))  # make_agent("x.onnx")

__all__ = ["OnnxAgent", "export_onnx"]
