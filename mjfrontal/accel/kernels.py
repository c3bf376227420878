"""Fused CPU kernels for the tail of a Table I conv block, relu(max_pool_2x2(batch_norm(conv))), and for
the pieces around it: the image conversion, the conv weights (batch norm folded in) and RMSprop's step.

torch runs batch norm, max-pool and relu as separate passes, and its channels-last bfloat16 kernels for the
first two are slow on a CPU: on the paper preset's batch of 32 they cost more than the convolutions. Here
each direction is one pass over the conv output (``block.cpp``). The library is compiled on first use with
the machine's C++ compiler into the cache folder (its checksum recorded and checked before each load) and
loaded with ctypes; ``available()`` says whether that worked, and callers fall back to torch's modules when
it did not. :mod:`.cpp_update` builds the same kernels
into a torch extension with the whole DQN update around them (``update.cpp``).
"""
from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import threading
import warnings
from pathlib import Path

import torch
import torch.nn.functional as F

from ..data.cache import cache_root, ensure

INSTALL = "pip install 'mjfrontal[accel]' (and a C++ compiler: g++ or clang++)"  # what the accelerators need
SOURCE = Path(__file__).with_name("block.cpp")
LIBRARY = "block.so"
FLAGS = ["-O3", "-march=native", "-fopenmp-simd", "-fno-math-errno", "-ffp-contract=off", "-shared", "-fPIC",
         "-std=c++17"]
ABI_VERSION = 8


class KernelBuildError(RuntimeError):
    """A C++ accelerator that did not build or load here (the compiler's error in the message)."""


def _cpu_flags() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next((line for line in f if line.startswith("flags")), "")
    except OSError:
        return platform.processor()


def _compiler() -> tuple[str, str]:
    """The C++ compiler ($CXX, else g++, c++ or clang++) and its ``--version`` output."""
    compiler = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++") or shutil.which("clang++")
    if compiler is None:
        raise KernelBuildError("no C++ compiler found (set $CXX, or install g++)")
    return compiler, compiler_version(compiler)


def compiler_version(compiler: str) -> str:
    """``compiler --version``'s output (part of every kernel cache key)."""
    try:
        result = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=60,
                                check=False)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise KernelBuildError(f"cannot run the C++ compiler {compiler!r}: {e}") from e
    if result.returncode != 0:
        raise KernelBuildError(f"{compiler} --version failed:\n{result.stderr[-2000:]}")
    return result.stdout


def build(cache_dir: str | os.PathLike | None = None) -> Path:
    """Compile ``block.cpp`` and return the library's path. Built once per source, compiler (and its
    version), flags and CPU into a cache folder that records the library's checksum; a cached library is
    checked against it before use and built again when damaged."""
    compiler, version = _compiler()
    key = hashlib.sha256(b"\0".join([SOURCE.read_bytes(), compiler.encode(), version.encode(),
                                     " ".join(FLAGS).encode(), _cpu_flags().encode()])).hexdigest()[:16]
    folder = cache_root(cache_dir) / "kernels" / f"block-{key}"

    def compile_into(tmp: Path) -> dict:
        try:
            result = subprocess.run([compiler, *FLAGS, str(SOURCE), "-o", str(tmp / LIBRARY)],
                                    capture_output=True, text=True, check=False)
        except OSError as e:
            raise KernelBuildError(f"cannot run the C++ compiler {compiler!r}: {e}") from e
        if result.returncode != 0:
            raise KernelBuildError(f"{compiler} failed on {SOURCE}:\n{result.stderr[-2000:]}")
        return {"compiler": compiler, "version": (version.strip().splitlines() or [""])[0], "flags": FLAGS}

    ensure(folder, compile_into, expect=(LIBRARY,))
    return folder / LIBRARY


class once:
    """``fn()``'s result, or the KernelBuildError (or OSError) it raised, computed once per process:
    ``available()`` runs on every forward pass, and ``lru_cache`` keeps no exception, so a failing compiler
    would run again each time."""

    def __init__(self, fn):
        self.fn, self.lock, self.outcome = fn, threading.Lock(), None
        functools.update_wrapper(self, fn)

    def _run(self) -> tuple:
        if self.outcome is None:
            with self.lock:
                if self.outcome is None:
                    try:
                        self.outcome = (self.fn(), None)
                    except (KernelBuildError, OSError) as e:
                        self.outcome = (None, e)
        return self.outcome

    def __call__(self):
        value, error = self._run()
        if error is not None:
            raise KernelBuildError(str(error)) from error  # a new exception: a re-raised one grows its traceback
        return value

    def ok(self) -> bool:
        return self._run()[1] is None


# the C entry points block.cpp exports, exactly (checked in the library before it is loaded)
EXPORTS = frozenset({"mjf_abi_version", "mjf_supports_channels", "mjf_rmsprop_step",
                     *(f"mjf_{op}_{suffix}" for op in ("forward_train", "backward_train", "pool_relu", "conv_weights",
                                                       "images_to_nhwc", "images_to_s2d")
                       for suffix in ("f32", "bf16"))})


def exported_symbols(path: str | os.PathLike) -> set[str]:
    """The dynamic symbols ``path`` defines, read by binutils' (or LLVM's) ``nm`` without loading it."""
    nm = shutil.which("nm") or shutil.which("llvm-nm")
    if nm is None:
        raise KernelBuildError(f"cannot check {path} before loading it: no nm (binutils) found")
    try:
        result = subprocess.run([nm, "-D", "--defined-only", str(path)], capture_output=True, text=True,
                                timeout=60, check=False)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise KernelBuildError(f"cannot run {nm} on {path}: {e}") from e
    if result.returncode != 0:
        raise KernelBuildError(f"{path}: not a shared library nm can read ({result.stderr.strip()[-300:]})")
    return {line.split()[-1] for line in result.stdout.splitlines() if len(line.split()) >= 3}


def check_exports(path: str | os.PathLike, expected: frozenset[str] = EXPORTS, prefix: str = "mjf_") -> None:
    """Refuse a library whose ``prefix`` symbols are not exactly ``expected`` (a foreign or planted library,
    however its cache folder was sealed), before it is loaded and can run anything."""
    found = {name for name in exported_symbols(path) if name.startswith(prefix)}
    if found != expected:
        missing, extra = sorted(expected - found), sorted(found - expected)
        raise KernelBuildError(f"{path} is not mjfrontal's kernel library: "
                               + "; ".join(part for part in (f"missing {', '.join(missing[:4])}" if missing else "",
                                                            f"unexpected {', '.join(extra[:4])}" if extra else "")
                                           if part))


@once
def _library() -> ctypes.CDLL:
    path = build()
    try:
        check_exports(path)
        lib = ctypes.CDLL(str(path))
        if lib.mjf_abi_version() != ABI_VERSION:
            raise KernelBuildError(f"{path} has kernel ABI {lib.mjf_abi_version()}, expected {ABI_VERSION}")
    except (KernelBuildError, OSError) as e:
        warnings.warn(f"mjfrontal.accel: {e}; using torch's modules instead", RuntimeWarning, stacklevel=2)
        raise
    return lib


def available() -> bool:
    """The kernels built and loaded on this machine (tried once per process)."""
    return _library.ok()


def require(what: str) -> None:
    """Raise a :class:`KernelBuildError` naming ``what`` asked for the kernels, why they did not build and
    what to install, unless they are available."""
    require_built(_library, what, "the C++ kernels")


def require_built(loader, what: str, thing: str) -> None:
    """Unless the ``once`` ``loader`` succeeds, a :class:`KernelBuildError` saying ``what`` needs ``thing``,
    what to install, and what the build said."""
    if not loader.ok():
        try:
            loader()
        except KernelBuildError as e:
            raise KernelBuildError(f"{what} needs {thing} of mjfrontal.accel, which did not build here: "
                                   f"{INSTALL}. The build said: {e}") from e


_SUFFIX = {torch.float32: "f32", torch.bfloat16: "bf16"}
_INT = ctypes.c_int


def _ptr(t: torch.Tensor) -> ctypes.c_void_p:
    return ctypes.c_void_p(t.data_ptr())


def _nhwc(x: torch.Tensor) -> torch.Tensor:
    """``x`` as the kernels take it: a channels-last (N, C, H, W) float32/bfloat16 map of a supported C."""
    if x.dtype not in _SUFFIX or x.dim() != 4:
        raise TypeError(f"fused kernels take (N, C, H, W) float32 or bfloat16 maps, not {x.dtype} {tuple(x.shape)}")
    if not _library().mjf_supports_channels(_INT(x.shape[1])):
        raise ValueError(f"fused kernels are built for Table I's 16, 32 and 64 channels, not {x.shape[1]}")
    return x.contiguous(memory_format=torch.channels_last)


def _pooled_like(y: torch.Tensor) -> torch.Tensor:
    n, c, h, w = y.shape
    return torch.empty((n, c, h // 2, w // 2), dtype=y.dtype, memory_format=torch.channels_last)


def bn_pool_relu_forward(y: torch.Tensor, gamma: torch.Tensor, beta: torch.Tensor, eps: float):
    """Training forward of relu(max_pool2d(batch_norm(y), 2)) with batch statistics: (out, slots, mean,
    var, invstd), var biased; ``slots`` is what :func:`bn_pool_relu_backward` needs of each pooled value."""
    y = _nhwc(y)
    n, c, h, w = y.shape
    out = _pooled_like(y)
    slots = torch.empty(out.shape, dtype=torch.int16, memory_format=torch.channels_last)
    mean, var, invstd = torch.empty(c), torch.empty(c), torch.empty(c)
    gamma, beta = gamma.detach().float().contiguous(), beta.detach().float().contiguous()
    getattr(_library(), f"mjf_forward_train_{_SUFFIX[y.dtype]}")(
        _ptr(y), _INT(n), _INT(h), _INT(w), _INT(c), _ptr(gamma), _ptr(beta), ctypes.c_float(eps),
        _ptr(out), _ptr(mean), _ptr(var), _ptr(invstd), _ptr(slots))
    return out, slots, mean, var, invstd


def bn_pool_relu_backward(y: torch.Tensor, gout: torch.Tensor, slots: torch.Tensor, gamma: torch.Tensor,
                          mean: torch.Tensor, invstd: torch.Tensor):
    """The gradients (dy, dgamma, dbeta) of :func:`bn_pool_relu_forward` for ``gout``, the pooled output's."""
    gout = _nhwc(gout.to(y.dtype))
    n, c, h, w = y.shape
    dy = torch.empty_like(y, memory_format=torch.channels_last)
    dgamma, dbeta = torch.empty(c), torch.empty(c)
    gamma = gamma.detach().float().contiguous()
    getattr(_library(), f"mjf_backward_train_{_SUFFIX[y.dtype]}")(
        _ptr(y), _ptr(gout), _ptr(slots), _INT(n), _INT(h), _INT(w), _INT(c), _ptr(gamma), _ptr(mean),
        _ptr(invstd), _ptr(dy), _ptr(dgamma), _ptr(dbeta))
    return dy, dgamma, dbeta


class _BNReluPool(torch.autograd.Function):
    @staticmethod
    def forward(ctx, y, gamma, beta, eps):
        y = _nhwc(y)
        out, slots, mean, var, invstd = bn_pool_relu_forward(y, gamma, beta, eps)
        ctx.save_for_backward(y, slots, gamma, mean, invstd)
        ctx.mark_non_differentiable(mean, var)
        return out, mean, var

    @staticmethod
    def backward(ctx, gout, _gmean, _gvar):
        y, slots, gamma, mean, invstd = ctx.saved_tensors
        return *bn_pool_relu_backward(y, gout, slots, gamma, mean, invstd), None


def check_batch_norm(bn: torch.nn.BatchNorm2d) -> None:
    if not bn.affine or (bn.track_running_stats and bn.momentum is None):
        raise ValueError("the fused kernels need an affine BatchNorm2d with a momentum (not a cumulative average)")


@torch.no_grad()
def update_running_stats(bn: torch.nn.BatchNorm2d, mean: torch.Tensor, var: torch.Tensor, count: int) -> None:
    """What torch's batch norm does to its running statistics after a training forward over ``count``
    values per channel with these batch statistics (``var`` biased)."""
    if bn.track_running_stats:
        bn.num_batches_tracked.add_(1)
        bn.running_mean.lerp_(mean, bn.momentum)
        bn.running_var.lerp_(var * (count / max(count - 1, 1)), bn.momentum)


def bn_relu_pool(y: torch.Tensor, bn: torch.nn.BatchNorm2d) -> torch.Tensor:
    """``relu(max_pool2d(bn(y), 2))`` for a module in training mode, with the running statistics updated
    the way torch updates them (momentum, unbiased variance). Channels-last output, in ``y``'s dtype."""
    check_batch_norm(bn)
    out, mean, var = _BNReluPool.apply(y, bn.weight, bn.bias, bn.eps)
    update_running_stats(bn, mean, var, y.numel() // y.shape[1])
    return out


def pool_relu(y: torch.Tensor) -> torch.Tensor:
    """``relu(max_pool2d(y, 2))`` (inference, no autograd), channels-last."""
    y = _nhwc(y)
    n, c, h, w = y.shape
    out = _pooled_like(y)
    getattr(_library(), f"mjf_pool_relu_{_SUFFIX[y.dtype]}")(_ptr(y), _INT(n), _INT(h), _INT(w), _INT(c), _ptr(out))
    return out


def images_to_nhwc(x: torch.Tensor, dtype: torch.dtype, scale: float, s2d: bool = False) -> torch.Tensor:
    """uint8 (N, 3, H, W) images -> ``x.to(dtype) * scale`` in channels-last memory, in one pass.

    ``s2d``: space-to-depth by 2, giving (N, 12, H/2, W/2) with channel (2a + b) * 3 + c holding pixel
    (2i + a, 2j + b) of colour c (see :func:`s2d_weight`)."""
    if x.dtype != torch.uint8 or x.dim() != 4 or x.shape[1] != 3 or (s2d and (x.shape[2] % 2 or x.shape[3] % 2)):
        raise TypeError(f"expected uint8 (N, 3, H, W) images{' with even H and W' if s2d else ''}, "
                        f"got {x.dtype} {tuple(x.shape)}")
    x = x.contiguous()
    n, c, h, w = x.shape
    shape = (n, 12, h // 2, w // 2) if s2d else (n, c, h, w)
    out = torch.empty(shape, dtype=dtype, memory_format=torch.channels_last)
    getattr(_library(), f"mjf_images_to_{'s2d' if s2d else 'nhwc'}_{_SUFFIX[dtype]}")(
        _ptr(x), _INT(n), _INT(c), _INT(h), _INT(w), ctypes.c_float(scale), _ptr(out))
    return out


def s2d_weight(weight: torch.Tensor) -> torch.Tensor:
    """A (O, 3, 5, 5) stride-2 kernel as the (O, 12, 3, 3) stride-1 kernel of the space-to-depth input:
    zero-pad to 6x6, then kernel row 2p + a, column 2q + b becomes tap (p, q) of channel (2a + b) * 3 + c.
    Differentiable, so the gradient reaches the original weight."""
    o, c, kh, kw = weight.shape
    if (c, kh, kw) != (3, 5, 5):
        raise ValueError(f"s2d_weight expects a (O, 3, 5, 5) kernel, got {tuple(weight.shape)}")
    w = F.pad(weight, (0, 1, 0, 1)).reshape(o, c, 3, 2, 3, 2)  # [o, c, p, a, q, b]
    return w.permute(0, 3, 5, 1, 2, 4).reshape(o, 12, 3, 3).contiguous(memory_format=torch.channels_last)


def conv_weights(conv: torch.nn.Conv2d, dtype: torch.dtype, s2d: bool = False,
                 bn: torch.nn.BatchNorm2d | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """``conv``'s weight and bias in ``dtype`` (channels-last), in one pass: with ``bn``, its running
    statistics folded in (inference); with ``s2d``, the first conv's kernel as :func:`s2d_weight` lays it out.
    Not differentiable. The fold is torch's expression in the same order, with a correctly rounded sqrt:
    torch's vectorised one (SLEEF, 0.5001 ulp) rounds a scale differently about once in a hundred channels."""
    w = conv.weight.detach()
    o, i, k, _ = w.shape
    if s2d and (i, k) != (3, 5):
        raise ValueError(f"s2d expects a (O, 3, 5, 5) kernel, got {tuple(w.shape)}")
    if w.dtype != torch.float32 or conv.bias is None:
        raise TypeError("conv_weights takes a float32 conv with a bias")
    w = w.contiguous(memory_format=torch.channels_last)
    w_out = torch.empty((o, 12, 3, 3) if s2d else tuple(w.shape), dtype=dtype, memory_format=torch.channels_last)
    b_out = torch.empty(o, dtype=dtype)
    stats = [None] * 4
    if bn is not None:
        stats = [t.detach().float().contiguous() for t in (bn.weight, bn.bias, bn.running_mean, bn.running_var)]
    getattr(_library(), f"mjf_conv_weights_{_SUFFIX[dtype]}")(
        _ptr(w), _ptr(conv.bias.detach().contiguous()), _INT(o), _INT(k), _INT(i), _INT(int(s2d)),
        *[None if t is None else _ptr(t) for t in stats], ctypes.c_float(bn.eps if bn is not None else 0.0),
        _ptr(w_out), _ptr(b_out))
    return w_out, b_out
