"""The paper's MDP: five discrete moves on the HPID pose grid."""
from __future__ import annotations

import numpy as np
from gymnasium import spaces

from ..data import PANS, TILTS
from ..data.grid import PAN_INDEX, TILT_INDEX
from ..fields import check_integer, check_real
from .base import FrontalShotBase

# The authors' action order, so their weights run unchanged: (name, tilt index step, pan index step).
ACTIONS = (("stay", 0, 0), ("up", -1, 0), ("down", 1, 0), ("left", 0, -1), ("right", 0, 1))


class FrontalShotEnv(FrontalShotBase):
    """The paper's MDP: five discrete moves of the drone on the HPID pose grid, scored by how frontal its view is.

    ## Description
    A drone orbits a still (or, with ``head_motion``, a turning) head at a fixed radius, on the Head Pose Image
    Database's pose grid: tilt in (-60, -30, -15, 0, 15, 30, 60) and pan in steps of 15 from -90 to 90 degrees.
    It sees a 64 x 64 crop of the face and must fly to the ``target`` view (frontal by default). Passalis &
    Tefas, EAIS 2018, Section III.

    ## Action Space
    ``Discrete(5)``, the authors' order (so their weights run unchanged):

    | Num | Action | Move |
    |---|---|---|
    | 0 | stay | none |
    | 1 | up | tilt index - 1 |
    | 2 | down | tilt index + 1 |
    | 3 | left | pan index - 1 |
    | 4 | right | pan index + 1 |

    The moves step the drone's orbit pose on the grid (mujoco: a flown move to the next grid pose); a move past
    a grid end leaves the pose unchanged. With a moving head the pose relative to the head, which the task
    scores, leaves the grid. An action is a Python int, a numpy integer scalar (``np.int64``, as SB3 passes) or
    a 0-d integer array, as Gymnasium's ``Discrete`` takes; a float (1.0 or 1.5: ``Discrete.contains`` refuses
    them too) or a bool (``Discrete.contains(True)`` is True only because Python's bool subclasses int; it
    refuses ``np.True_``; True as "up" would hide a bug) is a TypeError, an integer outside [0, 4] a ValueError.

    ## Observation Space
    ``Box(0, 255, (64, 64, 3), uint8)``: the drone camera's RGB face crop. ``crop="annotated"`` (default): the
    oracle crop (mujoco: the gimbal centres the face and zooms so that it fills the frame; lookup: the HPID's
    annotated face box). ``crop="detector"`` (mujoco): the crop of a face detector's box on the drone camera's
    wide frame, a blank (all-zero) frame or the last box when it finds none (:mod:`mjfrontal.envs.crop`).

    ``info``: ``tilt``, ``pan`` (the pose seen, relative to the head, degrees), ``error`` (Eq. 6 against the
    target), ``series``, ``subject``, ``drone_tilt``, ``drone_pan``, ``head_tilt``, ``head_pan``; after a flown
    step ``flight`` (the move's metrics, :mod:`mjfrontal.sim.flight`); with the detector ``crop``
    (``"detected"``, ``"kept"`` or ``"blank"``), ``face_box`` and ``face_score``.

    ## Rewards
    Eq. 7, ``1 - e / 0.05`` while the error ``e`` (Eq. 6: ``((dtilt/60)^2 + (dpan/90)^2) / 2`` from the target)
    is within 0.05, else 0; plus Eq. 8's bonus, +0.1 when the error fell and -0.15 when it rose. With
    ``reward="reference"`` (default) the bonus starts at the episode's third step, as the authors' code gives it
    (it reproduces their numbers); ``reward="paper"`` applies it from the first step, against the start pose.

    ## Starting State
    A series drawn from the split's pool and a grid pose (tilt, pan) drawn uniformly, from the env's seeded
    generator; the drone hovers there at rest. ``reset(options={"series": i, "tilt": t, "pan": p})`` sets any
    of them (grid degrees: a real number such as 15 or 15.0, else ValueError; TypeError for a bool or a string).

    ## Episode End
    Never terminated; truncated after ``max_episode_steps`` actions (50 in training, 20 in the paper's
    evaluation).

    ## Arguments
    Those of :class:`~mjfrontal.envs.base.FrontalShotBase`, all keyword only, in its four groups: the faces
    (``faces``, ``hpid``, ``dataset``, ``cache_dir``, ``split``, ``series``, ``train_persons``), the task
    (``target``, ``reward``, ``max_episode_steps``), what the drone sees (``backend``, ``crop``, ``fallback``,
    ``aim_error``, ``render_mode``) and a moving subject (``head_motion``, ``head_speed``, ``head_limits``)::

        env = gymnasium.make("mjfrontal/FrontalShot-v1", dataset="synthetic", crop="detector")

    ## Version History
    - v0: the paper's MDP on the flown and the lookup backends. The ``crop="detector"`` observation was added
      later under the same version: it is opted into, and the default episodes are unchanged bit for bit.
    - v1: the live 3D heads drawn at the level of detail ``HEAD_DETAIL`` ("medium": their observations differ
      from v0's by 0.88 grey levels mean abs; 2.5x faster to draw in software); v0 stays registered and draws
      them in full (``head_detail="full"``). The billboard's episodes are the same in both.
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

    def _checked_action(self, action) -> tuple[str, int, int]:
        return ACTIONS[check_integer(action, "action", 0, len(ACTIONS) - 1)]

    def _move(self, action: tuple[str, int, int]) -> tuple[dict, str]:
        name, d_tilt, d_pan = action
        ti = min(max(self.tilt_index + d_tilt, 0), len(TILTS) - 1)
        pi = min(max(self.pan_index + d_pan, 0), len(PANS) - 1)
        flight = self.backend.move_to(TILTS[ti], PANS[pi])
        self.tilt_index, self.pan_index = ti, pi
        self._arrive(TILTS[ti], PANS[pi])
        return flight, name


def _grid_index(options: dict, key: str, index: dict[int, int], rng: np.random.Generator) -> int:
    if key not in options:
        return int(rng.integers(len(index)))
    value = check_real(options[key], f"reset option {key!r}")
    if value not in index:
        raise ValueError(f"reset option {key!r} must be one of the grid values {sorted(index)}, got {options[key]!r}")
    return index[int(value)]  # a grid value: a whole number
