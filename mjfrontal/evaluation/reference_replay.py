"""The authors' simulator and evaluation loop restated in a few lines, independent of our env.

A plain dict from (series, tilt, pan) to the face crop, the authors' reward arithmetic, one RandomState for the
starts. Used to cross-check :mod:`mjfrontal.evaluation.protocol` at any seed and as the speed baseline of the
env benchmark.
"""
from __future__ import annotations

import numpy as np

from ..data import PANS, TILTS, FaceSet
from .protocol import PAPER_EPISODES, PAPER_STEPS

MEAN_BGR = np.array([109, 114, 131])


class ReplayEnv:
    """The authors' CameraControlEnv, minus rendering: observations are BGR float minus the mean, as theirs."""

    def __init__(self, faces: FaceSet, lo: int, hi: int, seed: int):
        self.images = {(s, t, p): np.asarray(faces.crop(s, t, p))[:, :, ::-1]
                       for s in range(lo, hi) for t in TILTS for p in PANS}
        self.lo, self.hi, self.rs = lo, hi, np.random.RandomState(seed)

    def reset(self):
        self.person = self.rs.randint(self.lo, self.hi)
        self.ti, self.pi = self.rs.randint(0, len(TILTS)), self.rs.randint(0, len(PANS))
        self.errors = []
        return self._obs()

    def step(self, action):
        if action == 1:
            self.ti = max(0, self.ti - 1)
        elif action == 2:
            self.ti = min(len(TILTS) - 1, self.ti + 1)
        elif action == 3:
            self.pi = max(0, self.pi - 1)
        elif action == 4:
            self.pi = min(len(PANS) - 1, self.pi + 1)
        tilt, pan = TILTS[self.ti], PANS[self.pi]
        error = (tilt / 60.0) ** 2 + (pan / 90.0) ** 2
        self.errors.append(error)
        reward = (2 - error) / 2.0
        reward = 0 if reward < 0.95 else (reward - 0.95) / 0.05
        if len(self.errors) > 2 and self.errors[-2] > self.errors[-1]:
            reward += 0.1
        elif len(self.errors) > 2 and self.errors[-2] < self.errors[-1]:
            reward += -0.15
        return self._obs(), reward

    def _obs(self):
        return self.images[(self.person, TILTS[self.ti], PANS[self.pi])] - MEAN_BGR


def replay_evaluate(q_bgr, faces: FaceSet, lo: int, hi: int, seed: int, episodes: int = PAPER_EPISODES,
                    steps: int = PAPER_STEPS):
    """(mean reward, mean |tilt|, mean |pan|) of a greedy agent given as ``q_bgr(obs_bgr_minus_mean) -> Q``."""
    env = ReplayEnv(faces, lo, hi, seed)
    rewards, tilts, pans = [], [], []
    for _ in range(episodes):
        obs, total = env.reset(), 0.0
        for _ in range(steps):
            obs, r = env.step(int(np.argmax(q_bgr(obs))))
            total += r
        rewards.append(total)
        tilts.append(abs(TILTS[env.ti]))
        pans.append(abs(PANS[env.pi]))
    return float(np.mean(rewards)), float(np.mean(tilts)), float(np.mean(pans))
