"""The paper's frontal error and reward (Eq. 6-9), in the two bonus variants.

``reference`` is the authors' code: the +0.1/-0.15 bonus only from an episode's third step (their
``len(errors) > 2``), which reproduces their published numbers. ``paper`` is Eq. 8 as written: every step
compares its error with the one before it, the start pose's error counting as e0.
"""
from __future__ import annotations

E_THRES = 0.05
BONUS_BETTER = 0.1
BONUS_WORSE = -0.15
VARIANTS = ("reference", "paper")


def frontal_error(tilt: float, pan: float, target: tuple[float, float] = (0.0, 0.0)) -> float:
    """Eq. 6, around a target pose: e = ((dtilt/60)^2 + (dpan/90)^2) / 2."""
    dt, dp = (tilt - target[0]) / 60.0, (pan - target[1]) / 90.0
    return 0.5 * (dt * dt + dp * dp)


def raw_reward(error: float, e_thres: float = E_THRES) -> float:
    """Eq. 7: 1 - e/e_thres inside the threshold, else 0."""
    return 1.0 - error / e_thres if error <= e_thres else 0.0


def bonus(error: float, previous: float, deadband: float = 0.0) -> float:
    """Eq. 8: +0.1 when the error fell, -0.15 when it rose (by more than ``deadband``)."""
    if error < previous - deadband:
        return BONUS_BETTER
    if error > previous + deadband:
        return BONUS_WORSE
    return 0.0


class EpisodeReward:
    """The per-step reward of one episode (Eq. 9), keeping the error history its variant needs."""

    def __init__(self, variant: str = "reference", e_thres: float = E_THRES, deadband: float = 0.0):
        if variant not in VARIANTS:
            raise ValueError(f"reward variant must be one of {VARIANTS}, got {variant!r}")
        self.variant, self.e_thres, self.deadband = variant, e_thres, deadband
        self.previous: float | None = None
        self.steps = 0

    def reset(self, start_error: float) -> None:
        self.previous = start_error if self.variant == "paper" else None
        self.steps = 0

    def __call__(self, error: float) -> float:
        self.steps += 1
        reward = raw_reward(error, self.e_thres)
        # reference: the authors' error list holds one entry per step; the bonus needs three of them
        if self.previous is not None and (self.variant == "paper" or self.steps >= 3):
            reward += bonus(error, self.previous, self.deadband)
        self.previous = error
        return reward
