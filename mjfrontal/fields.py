"""Checks of single values (:func:`check_integer`, :func:`check_real`, :func:`check_strength`) and of a config
dataclass's number fields (:func:`number_faults`, shared by DQNConfig, PPOConfig and PoseConfig). The bottom layer:
every layer checks its inputs with these. Every comparison with NaN is false (``nan <= 0`` too), so a range check
alone takes NaN: each float must first be finite."""
from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable

import numpy as np

Rule = tuple[str, Callable[[float], bool]]  # (what is expected, as words; the test)

POSITIVE: Rule = ("> 0", lambda v: v > 0)
NON_NEGATIVE: Rule = (">= 0", lambda v: v >= 0)
AT_LEAST_1: Rule = (">= 1", lambda v: v >= 1)
UNIT: Rule = ("in [0, 1]", lambda v: 0 <= v <= 1)
DISCOUNT: Rule = ("in (0, 1]", lambda v: 0 < v <= 1)
SEED_MAX = 2**32 - 1  # numpy's RandomState (the protocol's starts) and Gymnasium's seeding take [0, 2**32)
SEED: Rule = (f"in [0, {SEED_MAX}]", lambda v: 0 <= v <= SEED_MAX)


def number_faults(config, rules: dict[str, Rule]) -> list[str]:
    """``name=value (expected ...)`` for each number field of the dataclass ``config`` that is of the wrong type,
    not finite or breaks its rule. Every field annotated ``int`` or ``float`` is checked (``... | None``: None
    is taken), listed in ``rules`` or not; a bool is no number here."""
    faults = []
    for field in dataclasses.fields(config):
        annotation = field.type if isinstance(field.type, str) else getattr(field.type, "__name__", "")
        kind = annotation.removesuffix(" | None")
        value = getattr(config, field.name)
        if kind not in ("int", "float") or (value is None and annotation.endswith(" | None")):
            continue
        words, ok = rules.get(field.name, ("", lambda v: True))
        expected = ("an integer" if kind == "int" else "a finite number") + (f" {words}" if words else "")
        number = not isinstance(value, bool) and isinstance(value, numbers.Integral if kind == "int" else numbers.Real)
        if not (number and (isinstance(value, numbers.Integral) or math.isfinite(value)) and ok(value)):
            faults.append(f"{field.name}={value!r} (expected {expected})")
    return faults


def _scalar(value):
    """A 0-d numpy array as its scalar (SB3's ``predict`` returns a discrete action as one)."""
    return value[()] if isinstance(value, np.ndarray) and value.shape == () else value


def check_integer(value, what: str, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int: a Python or numpy integer (or a 0-d integer array), within [low, high] where given.
    Not a bool (Python's bool subclasses int by accident of history: True is no index), not a float (2.7 is
    no series, and 2.0 as an index hides a bug upstream): TypeError. Out of range: ValueError."""
    value = _scalar(value)
    expected = "an integer" + (f" in [{low}, {high}]" if high is not None else f" >= {low}" if low is not None else "")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{what} must be {expected}, got {value!r} ({type(value).__name__})")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ValueError(f"{what} must be {expected}, got {value!r}")
    return int(value)


def check_real(value, what: str, bounds: tuple[float, float] | None = None) -> float:
    """``value`` as a finite float (a Python or numpy int or float, not a bool or a string), within
    ``bounds`` (inclusive) when given."""
    value = _scalar(value)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{what} must be a real number, got {value!r} ({type(value).__name__})")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{what} must be finite, got {value!r}")
    if bounds is not None and not bounds[0] <= x <= bounds[1]:
        raise ValueError(f"{what} must be in [{bounds[0]:g}, {bounds[1]:g}], got {value!r}")
    return x


def check_strength(value, what: str) -> float:
    """A strength in [0, 1] (0 is off) as a float; a bool is taken as 1 or 0 (on or off)."""
    if isinstance(value, (bool, np.bool_)):
        return float(value)
    return check_real(value, what, (0.0, 1.0))
