"""The detector crop of the flown frame: a face detector run on the drone camera's wide frame, as a real drone would
have to (``crop="detector"``; the crop names and the fallback rules are in :mod:`mjfrontal.data.crops`).

The mujoco backend renders the wide frame (:mod:`mjfrontal.sim.wide`) with the gimbal aimed at the head centre off
by a seeded aiming error, :class:`mjfrontal.data.detector.FaceDetector` looks for the face in it, and the paper's
crop is taken from the box it returns. When it finds no face, ``fallback`` decides: ``"keep"`` (default) crops the
last box found in this episode at its place in the frame, or gives a blank (all-zero) frame if the episode has
found none yet; ``"blank"`` a blank frame.

``info`` then carries ``crop`` (``"detected"``, ``"kept"`` or ``"blank"``), ``face_box`` (the (x, y, w, h)
pixel box in the wide frame that was cropped, None for a blank frame) and ``face_score`` (the detector's score
on this frame, None when it found nothing).

The aiming error (degrees, about world z and upwards) is a bias drawn once per episode plus a jitter drawn each
frame, both normal with the standard deviations ``aim_error = (bias, jitter)``: a tracker that knows where the
person's head roughly is, and a gimbal that is not perfectly still. It comes from a generator of its own, seeded
from the env's seed without taking numbers from the env's ``np_random``, so the episode's starts and head motion
are those of the annotated mode with the same seed.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..data.crops import check_crop
from ..data.grid import OBS_SHAPE

if TYPE_CHECKING:
    from ..data.detector import Detection

AIM_ERROR = (1.5, 0.5)  # deg: per-episode bias, per-frame jitter (standard deviations per axis)


class DetectorCrop:
    """The detector-in-the-loop observation of a mujoco backend (see the module docstring)."""

    def __init__(self, backend, fallback: str = "keep", aim_error: tuple[float, float] = AIM_ERROR):
        from ..data.detector import FaceDetector

        check_crop("detector", fallback)
        self.backend, self.fallback, self.aim_error = backend, fallback, tuple(float(v) for v in aim_error)
        self.detector = FaceDetector()
        self.rng: np.random.Generator | None = None
        self.box: Detection | None = None
        self.bias, self.frame = (0.0, 0.0), None
        self.last: dict[str, Any] = {"crop": "blank", "face_box": None, "face_score": None}

    def seed(self, env_rng: np.random.Generator) -> None:
        """A fresh aiming-error generator, spawned from the env's seed sequence (its draws left untouched)."""
        seed_seq = cast(np.random.SeedSequence, env_rng.bit_generator.seed_seq)  # gymnasium seeds with one
        self.rng = np.random.default_rng(seed_seq.spawn(1)[0])

    def _generator(self) -> np.random.Generator:
        if self.rng is None:
            raise RuntimeError("DetectorCrop.seed(env_rng) first: its aiming errors come from the env's seed")
        return self.rng

    def reset(self) -> None:
        """A new episode: no box found yet, a new aiming bias."""
        bias = self._generator().normal(0.0, self.aim_error[0], 2) if self.aim_error[0] > 0 else np.zeros(2)
        self.box, self.bias = None, (float(bias[0]), float(bias[1]))

    def observation(self) -> np.ndarray:
        from ..data.detector import crop_box

        jitter = self._generator().normal(0.0, self.aim_error[1], 2) if self.aim_error[1] > 0 else np.zeros(2)
        self.frame = frame = self.backend.wide_frame(self.bias[0] + jitter[0], self.bias[1] + jitter[1])
        found = self.detector(frame)
        if found is not None:
            self.box, status = found, "detected"
        elif self.fallback == "keep" and self.box is not None:
            status = "kept"
        else:
            status = "blank"
        box = None if status == "blank" else self.box
        self.last = {"crop": status, "face_box": None if box is None else _box(box),
                     "face_score": None if found is None else float(found.score)}
        if box is None:
            return np.zeros(OBS_SHAPE, np.uint8)
        return crop_box(frame, box)


def _box(d) -> tuple[float, float, float, float]:
    return float(d.x), float(d.y), float(d.w), float(d.h)
