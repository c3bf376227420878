"""Continuous control: commanded tilt and pan rates on the sphere, continuous poses."""
from __future__ import annotations

import numpy as np
from gymnasium import spaces

from ..data.grid import PAN_RANGE, TILT_RANGE
from .base import FrontalShotBase

RATE_MAX = 30.0  # deg/s at |action| = 1
DECISION_PERIOD = 0.5  # s per action: a full-rate action covers 15 deg, one grid step of pan


class FrontalShotContinuousEnv(FrontalShotBase):
    """Box([-1, 1]^2) action = (tilt rate, pan rate) as fractions of ``rate_max`` deg/s, held ``decision_period`` s.

    Poses are continuous within tilt [-60, 60] and pan [-90, 90] (the flight stops at the bounds). Actions
    outside [-1, 1] are clipped; non-finite actions raise. The reward is Eq. 7's raw reward on the continuous
    error plus Eq. 8's bonus (+0.1 / -0.15) when the error changes by more than ``bonus_deadband`` (so hovering
    at a pose, with its millimetre jitter, is neither rewarded nor punished); the default ``reward="paper"``
    applies it from the first step, against the start pose's error. ``reset(options=...)`` takes
    ``series``, ``tilt`` and ``pan`` (any real pose in range); missing ones are drawn uniformly.
    """

    def __init__(self, rate_max: float = RATE_MAX, decision_period: float = DECISION_PERIOD,
                 bonus_deadband: float = 1e-4, **kwargs):
        kwargs.setdefault("reward", "paper")  # Eq. 8 from the first step: no grid history to mimic here
        super().__init__(**kwargs)
        if rate_max <= 0 or decision_period <= 0:
            raise ValueError(f"rate_max and decision_period must be > 0, got {rate_max}, {decision_period}")
        self.rate_max, self.decision_period = float(rate_max), float(decision_period)
        self.reward_fn.deadband = float(bonus_deadband)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options, series = self._start_options(options)
        tilt = _option(options, "tilt", TILT_RANGE, self.np_random)
        pan = _option(options, "pan", PAN_RANGE, self.np_random)
        return self._start(int(series), tilt, pan)

    def step(self, action):
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (2,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be 2 finite numbers (tilt rate, pan rate) in [-1, 1], got {action}")
        tilt_rate, pan_rate = np.clip(action, -1.0, 1.0) * self.rate_max
        self._turn_head()
        flight = self.backend.fly_rates(float(tilt_rate), float(pan_rate), self.decision_period)
        self._arrive(*self.backend.pose())
        self.last_action = f"rates {tilt_rate:+.0f}/{pan_rate:+.0f} deg/s"
        self.steps += 1
        reward = self.reward_fn(self.error(self.tilt, self.pan))
        truncated = self.steps >= self.max_episode_steps
        return self.backend.observation(), reward, False, truncated, self._info(flight)


def _option(options: dict, key: str, bounds: tuple[float, float], rng: np.random.Generator) -> float:
    if key not in options:
        return float(rng.uniform(*bounds))
    value = float(options[key])
    if not bounds[0] <= value <= bounds[1]:
        raise ValueError(f"reset option {key!r} must be in [{bounds[0]:g}, {bounds[1]:g}], got {options[key]!r}")
    return value
