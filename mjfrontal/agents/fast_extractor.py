"""The Table I extractor of :mod:`.extractors`, computed faster on a CPU (bf16, channels-last, folded batch norm,
the fused kernels of :mod:`mjfrontal.accel`): the fast DQN's and PPO's."""
from __future__ import annotations

from typing import cast

import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from ..accel import kernels
from .extractors import TableIExtractor, flatten_maps

Block = tuple[nn.Conv2d, nn.BatchNorm2d, nn.Module, nn.Module]  # conv, batch norm, relu, pool


class FastTableIExtractor(TableIExtractor):
    """:class:`TableIExtractor` computed faster, the same function (float rounding aside where said).

    Each block computes relu(pool(bn(conv))): relu and max-pool commute exactly (values and gradients), and
    pooling first leaves relu a quarter of the elements. Channels-last memory format throughout.
    ``bf16``: the conv blocks run under bfloat16 autocast; the dense layers stay float32 so Q-values (up to
    ~20) keep their precision.
    ``fused``: :meth:`prepare` gives the first conv a space-to-depth input (a 3x3 stride-1 conv of 12
    channels instead of a 5x5 stride-2 conv of 3, the same sums), and in training batch norm, pool and relu
    run as one kernel each way (:mod:`mjfrontal.accel.kernels`); the same function, float rounding aside.
    In inference (eval mode, no grad) batch norm is folded into the conv, and pool and relu are one pass.
    ``use_kernels``: the image conversion and pool + relu run as compiled kernels where they built (decided
    once, at construction); they give torch's values exactly (max and relu are exact), only faster.
    ``cache_folded``: keep the folded weights until :meth:`invalidate_folded` (for a network whose owner
    knows when it changes, as FastDoubleDQN's networks; tensor versions cannot tell, since SB3's target
    copy and torch's batch norm write through ``.data`` and inside kernels).
    """

    def __init__(self, observation_space: spaces.Box):
        super().__init__(observation_space)
        self.blocks = [cast(nn.Sequential, self.features[i:i + 4]) for i in range(0, len(self.features), 4)]
        self.bf16 = False
        self.fused = False
        self.native = False  # greedy actions through cpp_update.q_values (FastDoubleDQN sets it)
        self.use_kernels = kernels.available()  # tried once per process
        self.cache_folded = False
        self.frozen = "none"  # "convolutions" or "trunk" (with the hidden dense layers) fixed: FastDoubleDQN.freeze
        self._folded: dict[tuple[torch.dtype, bool], list[tuple[torch.Tensor, torch.Tensor]]] = {}  # (dtype, s2d)

    @property
    def dtype(self) -> torch.dtype:
        return torch.bfloat16 if self.bf16 else torch.float32

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """SB3's entry: (N, 3, 64, 64) images scaled to [0, 1]."""
        x = x.contiguous(memory_format=torch.channels_last)
        if not (self.training or torch.is_grad_enabled()):
            return self.inference(x.to(self.dtype))
        return self.train_features(x)

    def prepare(self, obs: torch.Tensor) -> torch.Tensor:
        """uint8 (N, 3, 64, 64) observations -> the first conv's input in one pass: channels-last, scaled
        by 1/255, in the conv dtype; space-to-depth when fused. Same values as SB3's float divide would
        give in this dtype, without its float copy."""
        if self.use_kernels:
            return kernels.images_to_nhwc(obs, self.dtype, 1 / 255, s2d=self.fused)
        return obs.contiguous(memory_format=torch.channels_last).to(self.dtype).mul_(1 / 255)

    def train_features(self, x: torch.Tensor) -> torch.Tensor:
        """Training mode: batch statistics, running statistics updated (``x`` from forward or prepare).
        With ``frozen`` convolutions they run as in inference and only the dense layers see gradients; with a
        frozen trunk the hidden dense layers too, and only the Q head is trained."""
        if self.frozen == "convolutions":
            return self._dense(self.conv_maps(x))
        if self.frozen == "trunk":
            return self.inference(x)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
            for i, (conv, bn, relu, pool) in enumerate(map(_parts, self.blocks)):
                if i == 0 and _is_s2d(x):
                    y = F.conv2d(x, kernels.s2d_weight(conv.weight), conv.bias)
                else:
                    y = conv(x)
                x = kernels.bn_relu_pool(y, bn) if self.fused else relu(pool(bn(y)))
        return self._dense(x)

    @torch.no_grad()
    def inference(self, x: torch.Tensor, folded: list | None = None) -> torch.Tensor:
        """Inference mode whatever the module's mode: running statistics, folded into the convs
        (``folded``: weights from :meth:`folded_weights`, e.g. taken before a training forward moved the
        running statistics, as when another thread trains meanwhile)."""
        return self._dense(self.conv_maps(x, folded))

    @torch.no_grad()
    def conv_maps(self, x: torch.Tensor, folded: list | None = None) -> torch.Tensor:
        """The conv blocks in inference mode (see :meth:`inference`): the last block's maps."""
        pool_relu = kernels.pool_relu if self.use_kernels else _pool_relu
        if folded is None:
            folded = self.folded_weights(s2d=_is_s2d(x))
        for (weight, bias), (conv, _, _, _) in zip(folded, map(_parts, self.blocks), strict=True):
            x = pool_relu(F.conv2d(x, weight, bias, 1 if weight.shape[1] == 12 else conv.stride))
        return x

    def _dense(self, x: torch.Tensor) -> torch.Tensor:
        return self.hidden(flatten_maps(x))

    def folded_weights(self, s2d: bool = False) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Each block's conv with batch norm's running statistics folded in, in the conv dtype (the first
        as its space-to-depth kernel with ``s2d``)."""
        key = (self.dtype, s2d)
        if self.cache_folded and key in self._folded:
            return self._folded[key]
        if self.fused:  # one C pass; torch's fold below stays the unfused path's, to the bit
            folded = [kernels.conv_weights(conv, self.dtype, s2d=s2d and i == 0, bn=bn)
                      for i, (conv, bn, _, _) in enumerate(map(_parts, self.blocks))]
        else:
            with torch.no_grad():
                folded = [_fold_bn(conv, bn) for conv, bn, _, _ in map(_parts, self.blocks)]
                if s2d:
                    folded[0] = (kernels.s2d_weight(folded[0][0]), folded[0][1])
                folded = [(w.to(self.dtype), b.to(self.dtype)) for w, b in folded]
        if self.cache_folded:
            self._folded[key] = folded
        return folded

    def invalidate_folded(self) -> None:
        self._folded.clear()


def _parts(block: nn.Sequential) -> Block:
    """A block's conv, batch norm, relu and pool, typed (TableINet's blocks)."""
    conv, bn, relu, pool = block
    return cast(Block, (conv, bn, relu, pool))


def _is_s2d(x: torch.Tensor) -> bool:
    return x.shape[1] == 12  # Table I's input has 3 channels; prepare() makes 12 of them when fused


def _fold_bn(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """The weight and bias of the conv computing bn(conv(x)) with batch norm's running statistics."""
    mean, var, bias = bn.running_mean, bn.running_var, conv.bias
    assert mean is not None and var is not None and bias is not None  # Table I's, as TableINet builds them
    scale = bn.weight / torch.sqrt(var + bn.eps)
    weight = (conv.weight * scale.reshape(-1, 1, 1, 1)).contiguous(memory_format=torch.channels_last)
    return weight, (bias - mean) * scale + bn.bias


def _pool_relu(x: torch.Tensor) -> torch.Tensor:
    return torch.relu(_max_pool_2x2(x))


def _max_pool_2x2(x: torch.Tensor) -> torch.Tensor:
    """max_pool2d(x, 2) (odd sizes floored) of a channels-last map, as two elementwise maxima."""
    n, c, h, w = x.shape
    v = x.permute(0, 2, 3, 1)[:, :h // 2 * 2, :w // 2 * 2].contiguous()  # NHWC
    v = v.reshape(n, h // 2, 2, w // 2, 2 * c)
    v = torch.maximum(v[:, :, 0], v[:, :, 1]).reshape(n, h // 2, w // 2, 2, c)
    return torch.maximum(v[:, :, :, 0], v[:, :, :, 1]).permute(0, 3, 1, 2)

