"""Optional dependencies, installed with one of the package's extras (deploy, sweep): importing one that is
missing raises :class:`MissingExtraError`, whose one-line message says what to install."""
from __future__ import annotations

import importlib
from types import ModuleType


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message names the extra that brings it."""


def require(module: str, extra: str, what: str) -> ModuleType:
    """``module`` imported, or a :class:`MissingExtraError`: ``what`` needs it, ``pip install 'mjfrontal[extra]'``."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(f"{what} needs {module}, which is not installed: "
                                f"pip install 'mjfrontal[{extra}]'") from exc
