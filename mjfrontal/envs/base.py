"""The base env: owns the face data, the observation backend, the episode's series and its reward."""
from __future__ import annotations

import os
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..data import FaceSet, load_faces, person_of
from ..data.crops import check_crop
from ..data.grid import OBS_SHAPE, check_target
from ..data.head_detail import check_head_detail
from ..fields import check_integer, check_real, check_strength
from .backends import BACKENDS, Backend, make_backend
from .crop import AIM_ERROR, DetectorCrop
from .motion import HeadMotion, relative_pose
from .reward import EpisodeReward, frontal_error

SPLITS = ("train", "test", "all")


class FrontalShotBase(gym.Env):
    """Shared machinery of the frontal-shot envs; subclasses define the action space, the check of an action and
    the drone's move (``_checked_action``, ``_move``: the rest of ``step`` is this class's).

    ## Arguments
    Keyword only, in four groups (the subclasses add their own; every one is checked, see below).

    The faces, and which series an episode may start in:

    - `faces` = `None`: a `FaceSet` (overrides the next two)
    - `hpid` = `None`: the HPID folder (Person01..Person15), else `$MJFRONTAL_HPID`
    - `dataset` = `None`: `"hpid"` or `"synthetic"` (the built-in procedural heads, flown around as live 3D heads by
      the mujoco backend); unset: the HPID when a path is configured, else the procedural heads
    - `cache_dir` = `None`: the decoded-image cache (default `$MJFRONTAL_CACHE` or `~/.cache/mjfrontal`)
    - `split` = `"train"`: `"train"` (persons 1-10 of the HPID), `"test"` or `"all"`
    - `series` = `None`: an explicit tuple of series indices (overrides `split`)
    - `train_persons` = `None`: persons in the train split (default two thirds: 10 of the HPID's 15)

    The task:

    - `target` = `(0, 0)`: the shot's (tilt, pan) in degrees, (0, 0) frontal; tilt in [-60, 60], pan in [-90, 90]
      (`TILT_RANGE`, `PAN_RANGE`: no reachable pose is outside)
    - `reward` = `"reference"`: `"reference"` (the authors' code) or `"paper"` (Eq. 8 as written)
    - `max_episode_steps` = `50`: actions before the episode is truncated (50 in training, 20 in evaluation); an
      integer >= 1

    What the drone sees:

    - `backend` = `"mujoco"`: `"mujoco"` (a quadrotor flown in MuJoCo, its gimbal camera rendered) or `"lookup"`
      (the paper's image replay: the face crop of the pose, no flight)
    - `crop` = `"annotated"`: where the 64 x 64 crop comes from: `"annotated"` (the oracle: the mujoco camera
      centres and zooms on the face; lookup shows the HPID's annotated box) or `"detector"` (mujoco only: a face
      detector on the drone camera's wide frame, :mod:`mjfrontal.envs.crop`)
    - `fallback` = `"keep"`: with the detector, when it finds no face: `"keep"` the episode's last box (a blank
      frame before the first), or `"blank"`
    - `aim_error` = `(1.5, 0.5)`: with the detector, the gimbal's aiming error off the head centre: (per-episode
      bias, per-frame jitter) standard deviations in degrees, each in [0, 30]
    - `render_mode` = `None`: `None` or `"rgb_array"` (the drone camera beside a third-person view, pose and action
      written on it)
    - `look_strength` = `0`: domain randomisation of the live 3D heads' render (mujoco backend, a FaceSet with
      `heads`, the annotated crop), a strength in [0, 1] (`True` is 1, `False` 0, off): each episode draws its
      look at reset from the env's generator (lamps, head colours, wall, camera roll, aim and zoom, and the
      frames' colour response, blur, noise and JPEG; :mod:`mjfrontal.sim.look`), after its start pose, so a seed
      gives the same start with it on or off and the same episode bit for bit; off draws nothing
    - `head_detail` = `None`: the live procedural heads' level of detail, a key of `HEAD_DETAILS`
      (`mjfrontal.data.heads`); `None`: the heads' own, by default `HEAD_DETAIL` (`"medium"`, chosen by
      the 64 x 64 frame's pixel error against `"full"`, the mesh the v0 ids draw; see the benchmarks page). The
      billboard is the same at every level

    A moving subject:

    - `head_motion` = `None`: `None` (a still head, the paper's task), `"turn"` or `"random_walk"`
      (:class:`~mjfrontal.envs.motion.HeadMotion`)
    - `head_speed` = `5.0`: degrees per step of the head's motion
    - `head_limits` = `(20, 45)`: the (tilt, pan) degrees the head stays within

    With a moving head, ``tilt``/``pan`` in ``info`` (and the error and reward) are the pose relative to the
    turned head; ``drone_tilt``/``drone_pan`` are the drone's orbit pose and ``head_tilt``/``head_pan`` the
    head's.

    ## Checked inputs
    Inputs are checked, not coerced (the subclasses document their actions). Where Gymnasium's own spaces
    decide, they are followed: ``Discrete`` takes Python and numpy integers (and 0-d integer arrays), never
    floats, so the series (in ``series`` and in the ``series`` reset option) must be an integer: 2.7 or 2.0
    raise TypeError instead of becoming series 2. Bools are refused as integers and as numbers everywhere,
    though ``Discrete.contains(True)`` is True: only because Python's bool subclasses int (the space refuses
    ``np.True_``, and never samples a bool). Reset-option poses (``tilt``, ``pan``) are real numbers (Python or
    numpy ints and floats), finite; a wrong type is a TypeError, a wrong value a ValueError naming the option.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, *,
                 # the faces, and which series an episode may start in
                 faces: FaceSet | None = None, hpid: str | os.PathLike | None = None, dataset: str | None = None,
                 cache_dir: str | None = None, split: str = "train", series: tuple[int, ...] | None = None,
                 train_persons: int | None = None,
                 # the task: the shot, its reward, the episode's length
                 target: tuple[float, float] = (0.0, 0.0), reward: str = "reference", max_episode_steps: int = 50,
                 # what the drone sees: the backend and where its 64 x 64 crop comes from
                 backend: str = "mujoco", crop: str = "annotated", fallback: str = "keep",
                 aim_error: tuple[float, float] = AIM_ERROR, render_mode: str | None = None,
                 look_strength: float = 0.0, head_detail: str | None = None,
                 # a moving subject
                 head_motion: str | None = None, head_speed: float = 5.0,
                 head_limits: tuple[float, float] = (20.0, 45.0)):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        max_episode_steps = check_integer(max_episode_steps, "max_episode_steps", low=1)
        target = check_target(target)
        if head_detail is not None:
            check_head_detail(head_detail)
        self.faces = load_faces(faces, hpid, dataset, cache_dir=cache_dir)
        self.series_pool = self._series_pool(split, series, train_persons)
        self.reward_fn = EpisodeReward(reward)
        self.target = target
        self.max_episode_steps = int(max_episode_steps)
        self.render_mode = render_mode
        self.backend_name = backend
        self.motion = None if head_motion is None else HeadMotion(head_motion, head_speed, *head_limits)
        self.backend: Backend = make_backend(backend, self.faces, head_detail)
        self.crop, self.detector_crop = crop, _detector_crop(crop, backend, self.backend, fallback, aim_error)
        self.look_strength = check_look_strength(look_strength, backend, self.faces, crop)
        self.observation_space = spaces.Box(0, 255, OBS_SHAPE, np.uint8)
        self.series, self.tilt, self.pan, self.steps = 0, 0.0, 0.0, 0
        self.drone_tilt, self.drone_pan, self.head_tilt, self.head_pan = 0.0, 0.0, 0.0, 0.0
        self.last_action = "none"

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Seed the env (Gymnasium's ``Env.reset``); the subclasses' ``reset`` calls it first. With the detector
        crop, a seed also reseeds the aiming error's own generator."""
        super().reset(seed=seed)
        if self.detector_crop is not None and (seed is not None or self.detector_crop.rng is None):
            self.detector_crop.seed(self.np_random)

    def _observe(self) -> np.ndarray:
        """The observation now: the backend's own crop, or the detector's crop of the wide frame."""
        return self.backend.observation() if self.detector_crop is None else self.detector_crop.observation()

    def _series_pool(self, split: str, series, train_persons) -> tuple[int, ...]:
        if series is not None:
            pool = tuple(check_integer(s, "series index") for s in series)
            bad = [s for s in pool if not 0 <= s < self.faces.n_series]
            if not pool or bad:
                raise ValueError(f"series must be a non-empty list in [0, {self.faces.n_series - 1}], got {series}")
            return pool
        if split == "all":
            return tuple(range(self.faces.n_series))
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        return self.faces.splits(train_persons)[split]

    def error(self, tilt: float, pan: float) -> float:
        return frontal_error(tilt, pan, self.target)

    def _start_options(self, options: dict | None) -> tuple[dict, int]:
        """The checked reset options and the episode's series (drawn from the pool unless given)."""
        options = dict(options or {})
        unknown = set(options) - {"series", "tilt", "pan"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; expected 'series', 'tilt', 'pan'")
        if "series" in options:
            return options, check_integer(options["series"], "reset option 'series'")
        return options, self.series_pool[int(self.np_random.integers(len(self.series_pool)))]

    def _start(self, series: int, tilt: float, pan: float) -> tuple[np.ndarray, dict]:
        """Start at the drone's orbit pose (tilt, pan), the head still or at its motion's start."""
        if not 0 <= series < self.faces.n_series:
            raise ValueError(f"reset option 'series' must be in [0, {self.faces.n_series - 1}], got {series}")
        self.series, self.steps, self.last_action = int(series), 0, "none"
        if self.look_strength:
            from ..sim.look import draw_look  # the mujoco backend's own: imports MuJoCo only when asked for

            self.backend.set_look(draw_look(self.np_random, self.look_strength))
        self.backend.reset(self.series, float(tilt), float(pan))
        self.head_tilt, self.head_pan = (0.0, 0.0) if self.motion is None else self.motion.reset(self.np_random)
        self.backend.set_head(self.head_tilt, self.head_pan)
        self._arrive(tilt, pan)
        self.reward_fn.reset(self.error(self.tilt, self.pan))
        if self.detector_crop is not None:
            self.detector_crop.reset()
        return self._observe(), self._info()

    def step(self, action):
        """Gymnasium's step: the action checked (before anything moves), the head's move, the drone's
        (:meth:`_move`, the task's own), then the reward and the observation of the new pose."""
        checked = self._checked_action(action)
        self._turn_head()
        flight, self.last_action = self._move(checked)
        self.steps += 1
        reward = self.reward_fn(self.error(self.tilt, self.pan))
        truncated = self.steps >= self.max_episode_steps
        return self._observe(), reward, False, truncated, self._info(flight)

    def _checked_action(self, action):
        """The task's action checked (TypeError or ValueError naming it), in the form :meth:`_move` takes."""
        raise NotImplementedError

    def _move(self, action) -> tuple[dict, str]:
        """Fly the drone by the checked action and :meth:`_arrive` at its new pose; the flight's metrics and the
        action as words (for ``render``)."""
        raise NotImplementedError

    def _turn_head(self) -> None:
        """The head's move of this step (before the drone's): nothing for a still head."""
        if self.motion is not None:
            self.head_tilt, self.head_pan = self.motion.step(self.np_random)
            self.backend.set_head(self.head_tilt, self.head_pan)

    def _arrive(self, tilt: float, pan: float) -> None:
        """The drone is at orbit pose (tilt, pan): set it and the pose relative to the head."""
        self.drone_tilt, self.drone_pan = tilt, pan
        self.tilt, self.pan = relative_pose(tilt, pan, self.head_tilt, self.head_pan)

    def _info(self, flight: dict | None = None) -> dict:
        info: dict[str, Any] = {"tilt": self.tilt, "pan": self.pan, "error": self.error(self.tilt, self.pan),
                "series": self.series, "subject": person_of(self.series),
                "drone_tilt": self.drone_tilt, "drone_pan": self.drone_pan,
                "head_tilt": self.head_tilt, "head_pan": self.head_pan}
        if flight:
            info["flight"] = flight
        if self.detector_crop is not None:
            info.update(self.detector_crop.last)
        return info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        frame = np.ascontiguousarray(self.backend.view())
        scale = frame.shape[0] / 256
        for row, text in enumerate((f"Tilt/Pan: {self.tilt:+.0f}/{self.pan:+.0f}", f"Action: {self.last_action}")):
            org = (int(10 * scale), int((25 + 25 * row) * scale))
            shadow = (org[0] + 1, org[1] + 1)  # same thickness: OpenCV's glyph advance grows with it
            cv2.putText(frame, text, shadow, cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (0, 0, 0), 1, cv2.LINE_AA)
            cv2.putText(frame, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (255, 255, 0), 1, cv2.LINE_AA)
        return frame

    def close(self) -> None:
        self.backend.close()


def check_look_strength(look_strength, backend_name: str, faces: FaceSet, crop: str = "annotated") -> float:
    """The checked strength of the per-episode look: 0 (off) or in (0, 1], only where the live heads are
    rendered."""
    strength = check_strength(look_strength, "look_strength")
    if strength and (backend_name != "mujoco" or faces.heads is None or crop != "annotated"):
        raise ValueError(f"look_strength={look_strength!r} randomises the live 3D heads' render: it needs "
                         f"backend='mujoco', a FaceSet with heads (dataset='synthetic') and crop='annotated'; got "
                         f"backend={backend_name!r}, {'heads' if faces.heads is not None else 'no heads'}, "
                         f"crop={crop!r}")
    return strength


def _detector_crop(crop: str, backend_name: str, backend: Backend, fallback: str, aim_error) -> DetectorCrop | None:
    """None for the annotated crop (the backend's own observation), else the detector crop; its options are
    checked either way."""
    check_crop(crop, fallback)
    expected = f"aim_error must be (bias, jitter) standard deviations in degrees, got {aim_error!r}"
    if isinstance(aim_error, (str, bytes)) or not hasattr(aim_error, "__len__"):
        raise TypeError(expected)
    if len(aim_error) != 2:
        raise ValueError(expected)
    bias, jitter = (check_real(v, f"aim_error[{i}]", (0.0, 30.0)) for i, v in enumerate(aim_error))
    aim = (bias, jitter)
    if crop == "annotated":
        return None
    if backend_name == "lookup":
        raise ValueError("crop='detector' with backend='lookup': the lookup backend replays a data set's crops, so "
                         "the detector's crops are a data set of their own (the HPID detector-crop data set): pass "
                         "faces=mjfrontal.data.load_hpid(PATH, crop='detector', fallback='keep') with the default "
                         "crop='annotated' (mjfrontal evaluate --crop detector does that); or use backend='mujoco', "
                         "which renders the drone camera's wide frame and runs the detector on it")
    return DetectorCrop(backend, fallback, aim)
