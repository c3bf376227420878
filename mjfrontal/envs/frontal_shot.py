"""The paper's MDP: five discrete moves on the HPID pose grid."""
from __future__ import annotations

import numpy as np
from gymnasium import spaces

from ..data.grid import PAN_INDEX, TILT_INDEX
from ..data import PANS, TILTS
from .base import FrontalShotBase, check_integer, check_real

# The authors' action order, so their weights run unchanged: (name, tilt index step, pan index step).
ACTIONS = (("stay", 0, 0), ("up", -1, 0), ("down", 1, 0), ("left", 0, -1), ("right", 0, 1))


class FrontalShotEnv(FrontalShotBase):
    """Discrete(5): 0 stay, 1 up (tilt index -1), 2 down (+1), 3 left (pan index -1), 4 right (+1).

    The moves step the drone's orbit pose on the grid; with a moving head (``head_motion``) the pose relative
    to the head, which the task scores, leaves the grid. A move past a grid end leaves the pose unchanged.
    Episodes are truncated, never terminated.
    ``reset(options={"series": i, "tilt": t, "pan": p})`` sets the start (grid degrees); any key left out
    is drawn from the env's seeded generator.

    Actions follow Gymnasium's ``Discrete``: a Python int, a numpy integer scalar (``np.int64``, as SB3 passes)
    or a 0-d integer array. Anything else is a TypeError: a float (1.0 or 1.5: ``Discrete.contains`` refuses
    them too) and a bool (``Discrete.contains(True)`` is True only because Python's bool subclasses int; it
    refuses ``np.True_``; True as "up" would hide a bug). An integer outside [0, 4] is a ValueError.
    Reset-option poses must be grid values (a real number such as 15 or 15.0), else ValueError (TypeError for
    a bool or a string).
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self.tilt_index, self.pan_index = 0, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options, series = self._start_options(options)
        self.tilt_index = _grid_index(options, "tilt", TILT_INDEX, self.np_random)
        self.pan_index = _grid_index(options, "pan", PAN_INDEX, self.np_random)
        obs, info = self._start(int(series), TILTS[self.tilt_index], PANS[self.pan_index])
        return obs, info

    def step(self, action):
        name, d_tilt, d_pan = ACTIONS[check_integer(action, "action", 0, len(ACTIONS) - 1)]
        ti = min(max(self.tilt_index + d_tilt, 0), len(TILTS) - 1)
        pi = min(max(self.pan_index + d_pan, 0), len(PANS) - 1)
        self._turn_head()
        flight = self.backend.move_to(TILTS[ti], PANS[pi])
        self.tilt_index, self.pan_index = ti, pi
        self._arrive(TILTS[ti], PANS[pi])
        self.last_action, self.steps = name, self.steps + 1
        error = self.error(self.tilt, self.pan)
        reward = self.reward_fn(error)
        truncated = self.steps >= self.max_episode_steps
        return self.backend.observation(), reward, False, truncated, self._info(flight)


def _grid_index(options: dict, key: str, index: dict[int, int], rng: np.random.Generator) -> int:
    if key not in options:
        return int(rng.integers(len(index)))
    value = check_real(options[key], f"reset option {key!r}")
    if value not in index:
        raise ValueError(f"reset option {key!r} must be one of the grid values {sorted(index)}, got {options[key]!r}")
    return index[value]
