"""On-drone deployment: a Q-network with its input preprocessing, exported to ONNX and run by onnxruntime."""
from .onnx import OnnxAgent, export_onnx

__all__ = ["OnnxAgent", "export_onnx"]
