"""Gymnasium envs of the frontal-shot task."""
from gymnasium.envs.registration import register

from .base import FrontalShotBase
from .continuous import FrontalShotContinuousEnv
from .frontal_shot import ACTIONS, FrontalShotEnv
from .reward import EpisodeReward, frontal_error, raw_reward

# v1: the live 3D heads drawn at the level of detail HEAD_DETAIL (their observations changed); v0 draws them in
# full, as before. The billboard's frames are the same in both.
for _name, _entry in (("FrontalShot", "frontal_shot:FrontalShotEnv"),
                      ("FrontalShotContinuous", "continuous:FrontalShotContinuousEnv")):
    register(id=f"mjfrontal/{_name}-v0", entry_point=f"mjfrontal.envs.{_entry}", kwargs={"head_detail": "full"})
    register(id=f"mjfrontal/{_name}-v1", entry_point=f"mjfrontal.envs.{_entry}")

__all__ = ["ACTIONS", "EpisodeReward", "FrontalShotBase", "FrontalShotContinuousEnv", "FrontalShotEnv", "frontal_error",
           "raw_reward"]
