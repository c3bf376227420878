"""Continuous control: commanded tilt and pan rates on the sphere, continuous poses."""
from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from ..data.grid import PAN_RANGE, TILT_RANGE
from ..fields import check_real
from .base import FrontalShotBase

# deg/s at |action| = 1: the action's full scale. Not SimParams.rate_limit (60 deg/s): that is the flight's own
# clip on any commanded rate, above this scale so that a full action flies as commanded on both backends.
RATE_MAX = 30.0
DECISION_PERIOD = 0.5  # s per action: a full-rate action covers 15 deg, one grid step of pan


class FrontalShotContinuousEnv(FrontalShotBase):
    """Continuous control of the frontal shot: commanded tilt and pan rates on the sphere, continuous poses.

    ## Description
    The task of :class:`~mjfrontal.envs.frontal_shot.FrontalShotEnv` (fly to the ``target`` view of the face,
    frontal by default) with the drone's orbit rates as the action: the pose, the error and the observation are
    continuous, beyond the paper's grid.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: (tilt rate, pan rate) as fractions of ``rate_max`` deg/s (30), each held
    ``decision_period`` s (0.5: a full-rate action covers 15 degrees, one grid step of pan). The flight stops at
    tilt [-60, 60] and pan [-90, 90]. An action is an array-like of exactly shape (2,), as Gymnasium's
    ``Box.contains`` demands: a (1, 2) or (2, 1) array is a ValueError, not flattened (a batch of one, or a
    transposed pair, is a bug upstream). Its dtype may be any integer or float, float64 included
    (``Box.contains`` would refuse it for not casting safely to float32, but the env computes the flight in
    float64 anyway); bool, complex, object and string arrays are a TypeError. Non-finite values raise
    ValueError; finite ones outside [-1, 1] are clipped, as SB3 clips its policies' actions to the Box.

    ## Observation Space
    ``Box(0, 255, (64, 64, 3), uint8)``, the face crop at the continuous pose, and the same ``info`` as the
    discrete env's (``crop``, ``face_box``, ``face_score`` with ``crop="detector"``). On the lookup backend the
    crop is that of the nearest grid pose.

    ## Rewards
    Eq. 7's raw reward on the continuous error plus Eq. 8's bonus (+0.1 / -0.15) when the error changes by more
    than ``bonus_deadband`` (so hovering at a pose, with its millimetre jitter, is neither rewarded nor
    punished); the default ``reward="paper"`` applies it from the first step, against the start pose's error.

    ## Starting State
    A series from the split's pool and a pose drawn uniformly in tilt [-60, 60] x pan [-90, 90], from the env's
    seeded generator; ``reset(options=...)`` takes ``series``, ``tilt`` and ``pan`` (any finite real pose in
    range, not a bool or a string).

    ## Episode End
    Never terminated; truncated after ``max_episode_steps`` actions.

    ## Arguments
    Its own: ``rate_max`` = 30 (deg/s at a full action) and ``decision_period`` = 0.5 (s), finite and > 0;
    ``bonus_deadband`` = 1e-4, finite and >= 0. ``reward`` defaults to ``"paper"`` here (no grid history to
    mimic). The rest are :class:`~mjfrontal.envs.base.FrontalShotBase`'s, keyword only, in its four groups: the
    faces, the task, what the drone sees (``backend``, ``crop``, ``fallback``, ``aim_error``, ``render_mode``)
    and a moving subject.

    ## Version History
    - v0: commanded rates held for a 0.5 s decision period, continuous poses, Eq. 7 + Eq. 8 with a 1e-4 dead
      band from the first step. The ``crop="detector"`` observation was added later under the same version: it
      is opted into, and the default episodes are unchanged bit for bit.
    - v1: the live 3D heads drawn at the level of detail ``HEAD_DETAIL`` ("medium": their observations differ
      from v0's by 0.88 grey levels mean abs; 2.5x faster to draw in software); v0 stays registered and draws
      them in full (``head_detail="full"``). The billboard's episodes are the same in both.
    """

    def __init__(self, rate_max: float = RATE_MAX, decision_period: float = DECISION_PERIOD,
                 bonus_deadband: float = 1e-4, **kwargs):
        kwargs.setdefault("reward", "paper")  # Eq. 8 from the first step: no grid history to mimic here
        super().__init__(**kwargs)
        self.rate_max = check_real(rate_max, "rate_max", (0.0, math.inf))
        self.decision_period = check_real(decision_period, "decision_period", (0.0, math.inf))
        if self.rate_max == 0 or self.decision_period == 0:
            raise ValueError(f"rate_max and decision_period must be > 0, got {rate_max}, {decision_period}")
        self.reward_fn.deadband = check_real(bonus_deadband, "bonus_deadband", (0.0, math.inf))
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options, series = self._start_options(options)
        tilt = _option(options, "tilt", TILT_RANGE, self.np_random)
        pan = _option(options, "pan", PAN_RANGE, self.np_random)
        return self._start(int(series), tilt, pan)

    def _checked_action(self, action) -> tuple[float, float]:
        """(tilt rate, pan rate) in deg/s."""
        try:
            action = np.asarray(action)
        except ValueError as exc:  # a ragged nesting of lists
            raise ValueError(f"action must be 2 finite numbers (tilt rate, pan rate), got {action!r}") from exc
        if action.dtype.kind not in "iuf":
            raise TypeError(f"action must be 2 finite numbers (tilt rate, pan rate), got dtype {action.dtype}: "
                            f"{action!r}")
        if action.shape != (2,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be 2 finite numbers (tilt rate, pan rate) of shape (2,), got shape "
                             f"{action.shape}: {action}")
        tilt_rate, pan_rate = np.clip(action.astype(np.float64), -1.0, 1.0) * self.rate_max
        return tilt_rate, pan_rate

    def _move(self, action: tuple[float, float]) -> tuple[dict, str]:
        tilt_rate, pan_rate = action
        flight = self.backend.fly_rates(float(tilt_rate), float(pan_rate), self.decision_period)
        self._arrive(*self.backend.pose())
        return flight, f"rates {tilt_rate:+.0f}/{pan_rate:+.0f} deg/s"


def _option(options: dict, key: str, bounds: tuple[float, float], rng: np.random.Generator) -> float:
    if key not in options:
        return float(rng.uniform(*bounds))
    return check_real(options[key], f"reset option {key!r}", bounds)
