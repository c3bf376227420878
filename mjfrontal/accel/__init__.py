"""Optional CPU accelerators for the DQN update, compiled on first use with the machine's C++ compiler.

- :mod:`.kernels`: ``block.cpp`` through ctypes: batch norm + pool + relu each way, the image conversion,
  the conv weights with batch norm folded in, RMSprop's step (``fused=True``);
- :mod:`.backward`: the training forward and backward of Table I's layers without autograd (``fused=True``);
- :mod:`.optim`: :class:`~.optim.FusedRMSprop`, torch's RMSprop with the kernel's step;
- :mod:`.cpp_update`: ``update.cpp``, the whole fused update as one torch C++ extension call (``native=True``).

They need a C++ compiler, and the extension also ninja: ``pip install 'mjfrontal[accel]'``. Each build's
outcome, success or failure, is kept for the process (:class:`.kernels.once`). Nothing else in the package
needs them: the plain Double DQN (:mod:`mjfrontal.agents.dqn`) is torch alone, and
:mod:`mjfrontal.agents.fast_dqn` uses these only where a config asks for them.
"""
from __future__ import annotations


def kernels_available() -> bool:
    """The fused kernels (``fused=True``) built and loaded here; tried once per process."""
    from . import kernels
    return kernels.available()


def cpp_update_available() -> bool:
    """The C++ update (``native=True``) built and loaded here; tried once per process."""
    from . import cpp_update
    return cpp_update.available()


def native_default(fused: bool, target_cache: bool) -> bool:
    """``native`` when not told: each update is one C++ call where it takes the fused update with the target
    cache and the extension builds."""
    return bool(fused and target_cache) and cpp_update_available()
