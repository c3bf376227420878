"""argparse types and actions shared by the command lines (``mjfrontal`` and the training scripts): a bad number
is refused where it is parsed, the message naming the flag. At the data layer, so that every layer above can use them
(TargetAction checks with the pose grid's check_target)."""
from __future__ import annotations

import argparse
import contextlib
import errno
import math
import re
import signal
import sys
import threading
from collections.abc import Callable

from .data.grid import check_target
from .fields import SEED_MAX


def parsed(text: str, convert, ok, expected: str):
    """``convert(text)`` if it converts and passes ``ok``, else argparse's error saying what was expected."""
    try:
        value = convert(text)
    except ValueError:
        value = None
    if value is None or not ok(value):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def count(text: str) -> int:
    """An integer >= 1 (episodes, steps, threads...)."""
    return parsed(text, int, lambda v: v >= 1, "an integer >= 1")


def seed(text: str) -> int:
    """A seed: an integer in [0, 2**32 - 1]."""
    return parsed(text, int, lambda v: 0 <= v <= SEED_MAX, f"an integer seed in [0, {SEED_MAX}]")


def non_negative(text: str) -> float:
    """A finite number >= 0 (a head speed)."""
    return parsed(text, float, lambda v: math.isfinite(v) and v >= 0, "a finite number >= 0")


class TargetAction(argparse.Action):
    """``--target``/``--shot TILT PAN``: checked by :func:`~mjfrontal.data.grid.check_target` (finite, tilt
    and pan within the pose grid's ranges), stored as a (tilt, pan) tuple."""

    def __call__(self, parser, namespace, values, option_string=None):
        try:
            setattr(namespace, self.dest, check_target(values, what=""))
        except (TypeError, ValueError) as exc:
            raise argparse.ArgumentError(self, str(exc)) from None


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Within the block, SIGTERM (``kill``, a batch system's stop) raises KeyboardInterrupt('SIGTERM') in the main
    thread as Ctrl-C does, so both stop a command at the same consistent point (see :func:`stopped`)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def stopped(exc: KeyboardInterrupt) -> tuple[str, int]:
    """The signal that stopped a command ('SIGINT' for Ctrl-C) and the exit code a shell gives it (128 + N)."""
    name = str(exc.args[0]) if exc.args else "SIGINT"
    return name, 128 + int(getattr(signal, name, signal.SIGINT))


# a write refused for room: no space left on the device, past the file size limit (ulimit -f), over the quota
NO_ROOM = (errno.ENOSPC, errno.EFBIG, errno.EDQUOT)


def no_room(exc: BaseException) -> bool:
    """Whether ``exc`` is a write refused for room: an OSError, or safetensors' writer naming the OS error."""
    if isinstance(exc, OSError):
        return exc.errno in NO_ROOM
    found = re.search(r"os error (\d+)", str(exc))
    return type(exc).__name__ == "SafetensorError" and found is not None and int(found.group(1)) in NO_ROOM


def run_command(work: Callable[[], int], prog: str, errors: tuple[type[BaseException], ...],
                after_stop: Callable[[], str]) -> int:
    """Run a command's ``work``: an expected error (``errors``) is one line naming ``prog`` and exit code 2, and
    so is a full disk, with what ``after_stop`` says; Ctrl-C or SIGTERM one line saying what ``after_stop``
    says (how to go on) and the shell's code for it."""
    with sigterm_as_interrupt():
        try:
            return work()
        except errors as exc:
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return 2
        except Exception as exc:
            if not no_room(exc):
                raise
            print(f"{prog}: error: no room to write ({exc}); make room, then: {after_stop()}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as exc:
            name, code = stopped(exc)
            print(f"{prog}: stopped by {name}; {after_stop()}", file=sys.stderr)
            return code
