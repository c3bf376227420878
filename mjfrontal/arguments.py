"""argparse types and actions shared by the command lines (``mjfrontal`` and the training scripts): a bad number
is refused where it is parsed, the message naming the flag. Below the CLI layer so that training/cli.py can use them
(it sits at the envs' level: ShotAction checks with the envs' check_target)."""
from __future__ import annotations

import argparse
import math

from .envs.base import check_target

SEED_MAX = 2**32 - 1  # numpy's RandomState (the protocol's starts) and Gymnasium's seeding take [0, 2**32)


def count(text: str) -> int:
    """An integer >= 1 (episodes, steps, threads...)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def seed(text: str) -> int:
    """A seed: an integer in [0, 2**32 - 1]."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed in [0, {SEED_MAX}], got {text!r}") from None
    if not 0 <= value <= SEED_MAX:
        raise argparse.ArgumentTypeError(f"expected an integer seed in [0, {SEED_MAX}], got {text!r}")
    return value


def non_negative(text: str) -> float:
    """A finite number >= 0 (a head speed)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


class ShotAction(argparse.Action):
    """``--target``/``--shot TILT PAN``: checked by :func:`~mjfrontal.envs.base.check_target` (finite, tilt
    and pan within the pose grid's ranges), stored as a (tilt, pan) tuple."""

    def __call__(self, parser, namespace, values, option_string=None):
        try:
            setattr(namespace, self.dest, check_target(values, what=""))
        except (TypeError, ValueError) as exc:
            raise argparse.ArgumentError(self, str(exc)) from None
