"""Adapting a trained network to a target domain from its unlabeled images: AdaBN (Li et al., ICLR-W 2017).

The batch norm statistics of every layer are re-estimated on the target images, read without their labels;
every weight stays as trained. It is the cheapest thing a drone team can do with footage of faces it never
annotated: the sim-to-real agent's convolutions then see real faces normalised as they saw procedural ones.
"""
from __future__ import annotations

import copy
from collections.abc import Callable
from typing import TypeVar

import numpy as np
import torch
from torch import nn

from ..data.grid import OBS_SHAPE

M = TypeVar("M", bound=nn.Module)  # a TableINet, or an ensemble of them (each member's layers adapted)


def adapt_batch_norm(net: M, images: np.ndarray, preprocess: Callable[[torch.Tensor], torch.Tensor]) -> M:
    """A copy of ``net`` (eval mode) whose batch norm running statistics are those of ``images``:
    (N, 64, 64, 3) uint8 RGB observations, passed through ``preprocess`` as the agent feeds its network.

    All images go through in one batch, so each layer's statistics are the exact mean and (unbiased) variance
    over the images, computed on the layer's input as the adapted layers below it normalise it."""
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[1:] != OBS_SHAPE or images.dtype != np.uint8 or len(images) < 2:
        raise ValueError(f"adapt_batch_norm needs (N >= 2, 64, 64, 3) uint8 images, got {images.shape} "
                         f"{images.dtype}")
    adapted = copy.deepcopy(net)
    norms = [m for m in adapted.modules() if isinstance(m, nn.BatchNorm2d)]
    if not norms:
        raise ValueError("adapt_batch_norm: the network has no batch norm layer to adapt")
    momenta = [m.momentum for m in norms]
    for m in norms:
        m.reset_running_stats()
        m.momentum = 1.0  # the running statistics become this one batch's
    adapted.train()
    with torch.no_grad():
        adapted(preprocess(torch.from_numpy(np.array(images))))  # a copy: the crops may be read-only
    for m, momentum in zip(norms, momenta, strict=True):
        m.momentum = momentum
    return adapted.eval()
