"""FastDoubleDQN's fused update as one C++ call (``update.cpp``): a torch extension built on first use, with
``torch.utils.cpp_extension``, from ``update.cpp`` and ``block.cpp`` into the kernel cache folder, where its
checksum is recorded and checked before each load (a damaged library is built again).

It runs the same ATen ops and kernels as the Python fused path, in the same order (the tests hold it to the
bit), with the double-Q target and the upper convs' weight gradients on a C++ worker thread. ``available()``
says whether it built; DQNConfig.resolved() picks the Python path when it did not. Building it needs ninja
(``pip install 'mjfrontal[accel]'``) besides the compiler.
"""
from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
from pathlib import Path

import torch

from ..data.cache import cache_root, ensure
from .kernels import FLAGS, INSTALL, SOURCE, KernelBuildError, _cpu_flags, compiler_version, once, require_built

UPDATE_SOURCE = SOURCE.with_name("update.cpp")
# block.cpp's flags (its kernels must round as the ctypes library's do); the extension adds its own PIC/shared.
CFLAGS = [f for f in FLAGS if f not in ("-shared", "-fPIC", "-std=c++17")] + ["-std=c++20", "-w"]
LIBRARY = "mjfrontal_update.so"


def build_dir(cache_dir: str | os.PathLike | None = None) -> Path:
    """The cache folder of the extension for these sources, flags, compiler (and its version), torch and CPU."""
    compiler = os.environ.get("CXX", "c++")  # what cpp_extension compiles with
    version = compiler_version(compiler)
    key = hashlib.sha256(b"\0".join([UPDATE_SOURCE.read_bytes(), SOURCE.read_bytes(), " ".join(CFLAGS).encode(),
                                     compiler.encode(), version.encode(), torch.__version__.encode(),
                                     _cpu_flags().encode()])).hexdigest()[:16]
    return cache_root(cache_dir) / "kernels" / f"update-{key}"


@once
def _ops():
    """Build the extension (in a temp folder: only the library is kept, its checksum recorded) or check the
    cached one against its checksum, then load it."""
    from torch.utils import cpp_extension

    _ninja_on_path()
    if not cpp_extension.is_ninja_available():
        raise KernelBuildError(f"the C++ update is built with ninja, which is not installed: {INSTALL}")
    folder, loaded = build_dir(), []

    def compile_into(tmp: Path) -> dict:
        try:
            path = cpp_extension.load(name="mjfrontal_update", sources=[str(UPDATE_SOURCE), str(SOURCE)],
                                      extra_cflags=CFLAGS, build_directory=str(tmp), is_python_module=False,
                                      verbose=False)
        except (RuntimeError, OSError, ImportError) as e:  # a compiler error, or no ninja
            raise KernelBuildError(f"cannot build the C++ update from {UPDATE_SOURCE}: {e}") from e
        loaded.append(True)  # by cpp_extension: only the library is kept, under a fixed name
        for leftover in tmp.iterdir():
            if leftover.name != Path(path).name:
                (shutil.rmtree if leftover.is_dir() else os.unlink)(leftover)
        os.replace(path, tmp / LIBRARY)
        return {"torch": torch.__version__, "cflags": CFLAGS}

    ensure(folder, compile_into, expect=(LIBRARY,))
    if not loaded:  # a sound library from an earlier build (a concurrent builder's, or this one's kept)
        torch.ops.load_library(str(folder / LIBRARY))
    return torch.ops.mjfrontal


def _ninja_on_path() -> None:
    """cpp_extension runs ``ninja`` from $PATH; the ninja package's binary may not be there (a venv's bin
    folder when the venv is not activated)."""
    try:
        import ninja
    except ImportError:
        return
    path = os.environ.get("PATH", "")
    if ninja.BIN_DIR not in path.split(os.pathsep):
        os.environ["PATH"] = os.pathsep.join([ninja.BIN_DIR, path]) if path else ninja.BIN_DIR


def available() -> bool:
    """The C++ update built and loaded on this machine (tried once per process)."""
    return _ops.ok()


def require(what: str) -> None:
    """Raise a :class:`KernelBuildError` naming ``what`` asked for the C++ update, why it did not build and
    what to install, unless it is available."""
    require_built(_ops, what, "the C++ update")


@dataclasses.dataclass
class UpdateArgs:
    """update.cpp's ``UpdateArgs``, field for field: one update's inputs (the op's schema names each field)."""
    observations: torch.Tensor  # the replay buffer's images (n, 3, H, W), uint8
    next_observations: torch.Tensor
    actions: torch.Tensor  # the batch's, (B, 1) int64
    rewards: torch.Tensor  # (B, 1)
    dones: torch.Tensor  # (B, 1), done and not a time limit
    inds: torch.Tensor  # the batch's replay entries
    missing: torch.Tensor  # the target cache's entries not valid: evaluated and filled in ``tq`` there
    tq: torch.Tensor  # the target cache, Q_target(s') per replay entry
    online: list[torch.Tensor]  # online_tensors(q_net)
    target: list[torch.Tensor]  # with ``missing``: the target's folded conv weights and biases, then dense_parameters
    stats: torch.Tensor  # loss sum, mean-Q sum, updates: the update's are added
    gamma: float
    huber_delta: float
    bn_eps: float
    bn_momentum: float
    conv_bf16: bool
    threaded: bool  # the double-Q target and the upper convs' weight gradients on update.cpp's worker thread
    # FusedRMSprop.kernel_state's (trained_parameters' order): the optimizer step is taken there too; empty: not
    square_avgs: list[torch.Tensor] = dataclasses.field(default_factory=list)
    steps: list[torch.Tensor] = dataclasses.field(default_factory=list)
    lr: float = 0.0
    alpha: float = 0.0
    rms_eps: float = 0.0


def dqn_update(args: UpdateArgs) -> list[torch.Tensor]:
    """One update in one call: [loss, then the gradients of trained_parameters(q_net), in that order]."""
    return _ops().dqn_update(**{f.name: getattr(args, f.name) for f in dataclasses.fields(args)})


def op_argument_names() -> list[str]:
    """The names of the built op's arguments (the schema in update.cpp), UpdateArgs' fields."""
    return [a.name for a in _ops().dqn_update.default._schema.arguments]


def q_values(obs: torch.Tensor, q_net) -> torch.Tensor:
    """``q_net``'s inference Q-values (running statistics folded in) of uint8 observations, in one call."""
    extractor = q_net.features_extractor
    return _ops().q_values(obs, online_tensors(q_net), extractor.blocks[0][1].eps, extractor.bf16)


def _modules(q_net):
    extractor = q_net.features_extractor
    linears = [m for m in [*extractor.hidden, *q_net.q_net] if isinstance(m, torch.nn.Linear)]
    return extractor.blocks, linears


def check_network(*q_nets) -> None:
    """update.cpp's network: Table I's three blocks (a 5x5 stride-2 first conv, stride 1 after), batch norm
    with running statistics and one eps and momentum, dense layers with biases."""
    for q_net in q_nets:
        blocks, linears = _modules(q_net)
        convs, bns = [b[0] for b in blocks], [b[1] for b in blocks]
        ok = (len(blocks) == 3 and convs[0].kernel_size == (5, 5) and convs[0].stride == (2, 2)
              and all(c.stride == (1, 1) and c.bias is not None for c in convs[1:])
              and all(b.track_running_stats and b.affine and b.momentum is not None for b in bns)
              and len({(b.eps, b.momentum) for b in bns}) == 1 and all(m.bias is not None for m in linears))
        if not ok:
            raise ValueError("the C++ update (native=True) takes Table I's network as TableIExtractor builds it")


def online_tensors(q_net) -> list[torch.Tensor]:
    """Per block: conv weight, bias, batch-norm weight, bias, running mean, variance, batches tracked; then
    each dense layer's weight and bias (update.cpp's ``online``)."""
    out = []
    for conv, bn, _, _ in _modules(q_net)[0]:
        out += [conv.weight, conv.bias, bn.weight, bn.bias, bn.running_mean, bn.running_var, bn.num_batches_tracked]
    return out + dense_parameters(q_net)


def trained_parameters(q_net) -> list[torch.Tensor]:
    """The parameters in the order of update.cpp's gradients."""
    convs = [t for conv, bn, _, _ in _modules(q_net)[0] for t in (conv.weight, conv.bias, bn.weight, bn.bias)]
    return convs + dense_parameters(q_net)


def dense_parameters(q_net) -> list[torch.Tensor]:
    """Each dense layer's weight and bias, the Q head's last."""
    return [t for m in _modules(q_net)[1] for t in (m.weight, m.bias)]
