"""Gymnasium envs of the frontal-shot task."""
from gymnasium.envs.registration import register

from .base import FrontalShotBase
from .continuous import FrontalShotContinuousEnv
from .frontal_shot import ACTIONS, FrontalShotEnv
from .reward import EpisodeReward, frontal_error, raw_reward

register(id="mjfrontal/FrontalShot-v0", entry_point="mjfrontal.envs.frontal_shot:FrontalShotEnv")
register(id="mjfrontal/FrontalShotContinuous-v0", entry_point="mjfrontal.envs.continuous:FrontalShotContinuousEnv")

__all__ = ["ACTIONS", "EpisodeReward", "FrontalShotBase", "FrontalShotContinuousEnv", "FrontalShotEnv", "frontal_error",
           "raw_reward"]
