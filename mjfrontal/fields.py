"""Checks of a config dataclass's number fields, shared by DQNConfig, PPOConfig and PoseConfig. Every comparison
with NaN is false (``nan <= 0`` too), so a range check alone takes NaN: each float field must first be finite."""
from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable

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
