"""A training forward and backward of Table I's conv blocks and dense layers without autograd, for the
fused DQN update: autograd's graph costs more per node than these small layers' kernels on a CPU.

The conv blocks run the same operations as autograd would on ``relu(pool(bn(conv(x))))`` under bfloat16
autocast (the same kernels, dtypes and roundings), with two differences that only move work in time:

- the running statistics are not touched by :meth:`ConvBlocksTraining.forward`; :meth:`commit_running_stats`
  applies them, so another thread may fold the old ones into inference weights meanwhile;
- in :meth:`ConvBlocksTraining.backward` the weight gradients of the upper convs are computed on a second
  thread (``pool``) while this one carries the input gradients down: the chain of input gradients is the
  critical path, the weight gradients hang off it. The first conv needs only its weight gradient.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from .kernels import bn_pool_relu_backward, bn_pool_relu_forward, check_batch_norm, conv_weights, update_running_stats


def _conv_backward(dy: torch.Tensor, x: torch.Tensor, w: torch.Tensor, stride: int, mask: list[bool]):
    return torch.ops.aten.convolution_backward(dy, x, w, [w.shape[0]] if mask[2] else None, [stride, stride],
                                               [0, 0], [1, 1], False, [0, 0], 1, mask)


def _s2d_weight_grad(grad: torch.Tensor) -> torch.Tensor:
    """The gradient of a (O, 3, 5, 5) kernel from that of its (O, 12, 3, 3) space-to-depth form (the
    inverse of kernels.s2d_weight's permutation, the zero padding dropped)."""
    o = grad.shape[0]
    g = grad.reshape(o, 2, 2, 3, 3, 3).permute(0, 3, 4, 1, 5, 2)  # [o, a, b, c, p, q] -> [o, c, p, a, q, b]
    return g.reshape(o, 3, 6, 6)[:, :, :5, :5]


def _set_grad(param: torch.nn.Parameter, grad: torch.Tensor) -> None:
    grad = grad.to(param.dtype).contiguous(memory_format=torch.channels_last if grad.dim() == 4
                                            else torch.contiguous_format)
    param.grad = grad if param.grad is None else param.grad + grad


class ConvBlocksTraining:
    """``blocks``: (conv, bn, relu, pool) module tuples; ``dtype``: the conv dtype; ``s2d``: the input is
    space-to-depth (kernels.images_to_nhwc), so the first conv runs as its 3x3 stride-1 form."""

    def __init__(self, blocks, dtype: torch.dtype, s2d: bool):
        for _, bn, _, _ in blocks:
            check_batch_norm(bn)
        self.blocks, self.dtype, self.s2d = blocks, dtype, s2d
        self._saved = None
        self._stats = []
        self.saved_shape: tuple[int, ...] | None = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The last block's output (channels-last, conv dtype), batch statistics; nothing requires grad."""
        saved, self._stats = [], []
        for i, (conv, bn, _, _) in enumerate(self.blocks):
            s2d = i == 0 and self.s2d
            w, b = conv_weights(conv, self.dtype, s2d=s2d)
            stride = 1 if s2d else conv.stride[0]
            y = F.conv2d(x, w, b, stride)
            out, slots, mean, var, invstd = bn_pool_relu_forward(y, bn.weight, bn.bias, bn.eps)
            saved.append((x, w, stride, y, slots, mean, invstd))
            self._stats.append((bn, mean, var, y.numel() // y.shape[1]))
            x = out
        self._saved = saved
        self.saved_shape = tuple(x.shape)
        return x

    def commit_running_stats(self) -> None:
        for bn, mean, var, count in self._stats:
            update_running_stats(bn, mean, var, count)
        self._stats = []

    def backward(self, grad: torch.Tensor, pool=None) -> None:
        """Accumulate the gradients of every conv and batch-norm parameter, from ``grad``, the gradient of
        :meth:`forward`'s output. ``pool``: an executor for the weight gradients (None: all on this thread)."""
        if self._saved is None:
            raise RuntimeError("backward needs a forward first (and runs once per forward)")
        saved, self._saved = self._saved, None
        weight_grads = {}  # block -> (dw, db), or the future of it
        for i in reversed(range(len(self.blocks))):
            _, bn, _, _ = self.blocks[i]
            x, w, stride, y, slots, mean, invstd = saved[i]
            dy, dgamma, dbeta = bn_pool_relu_backward(y, grad, slots, bn.weight, mean, invstd)
            _set_grad(bn.weight, dgamma)
            _set_grad(bn.bias, dbeta)
            args = (dy, x, w, stride, [False, True, True])
            if pool is not None and i > 0:
                weight_grads[i] = pool.submit(_conv_backward, *args)
            else:
                weight_grads[i] = _conv_backward(*args)
            if i > 0:
                grad = _conv_backward(dy, x, w, stride, [True, False, False])[0]
        for i, result in weight_grads.items():
            _, dw, db = result if isinstance(result, tuple) else result.result()
            conv = self.blocks[i][0]
            _set_grad(conv.weight, _s2d_weight_grad(dw) if i == 0 and self.s2d else dw)
            _set_grad(conv.bias, db)


class DenseTraining:
    """A stack of ``nn.Linear`` (each but the last followed by ``nn.ReLU``) trained without autograd: the
    same ops autograd would run (addmm forward; its backward formulas, in the layouts torch picks for a
    transposed weight), so the gradients are the same to the bit, without the graph's cost per node."""

    def __init__(self, modules):
        self.linears = [m for m in modules if isinstance(m, torch.nn.Linear)]
        kinds = [type(m) for m in modules]
        expected = [k for _ in self.linears for k in (torch.nn.Linear, torch.nn.ReLU)][:-1]
        if kinds != expected:
            raise ValueError(f"DenseTraining takes Linear, ReLU, ..., Linear modules, got {kinds}")
        self._inputs = None

    @torch.no_grad()
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        inputs = []
        for i, linear in enumerate(self.linears):
            inputs.append(x)
            x = torch.addmm(linear.bias, x, linear.weight.t())
            if i < len(self.linears) - 1:
                x = torch.relu(x)
        self._inputs = inputs
        return x

    @torch.no_grad()
    def backward(self, grad: torch.Tensor) -> torch.Tensor:
        """Accumulate the layers' gradients from ``grad`` (of the output); returns the input's gradient."""
        inputs, self._inputs = self._inputs, None
        for i in reversed(range(len(self.linears))):
            linear, x = self.linears[i], inputs[i]
            _set_grad(linear.weight, grad.t().mm(x))  # mm_mat2_backward for the transposed weight
            _set_grad(linear.bias, grad.sum(0))
            grad = grad.mm(linear.weight)
            if i > 0:
                grad = torch.ops.aten.threshold_backward(grad, x, 0)  # relu's backward, from its output
        return grad
