"""Trained Q-network weights: the format lives in :mod:`mjfrontal.agents.qnet` (next to rates.py and pose.py);
re-exported here, where training writes them."""
from __future__ import annotations

from ..agents.qnet import FORMAT, INPUT, average_qnets, load_qnet, rgb01_preprocess, save_qnet
from ..agents.weights import WeightsError, read_metadata

__all__ = ["FORMAT", "INPUT", "WeightsError", "average_qnets", "load_qnet", "read_metadata", "rgb01_preprocess",
           "save_qnet"]
