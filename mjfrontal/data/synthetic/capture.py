"""How the studio photographs a head for a pose label: the capture geometry and the session's randomisation.

The default ``Capture()`` is the geometric one the built-in heads were always rendered with: the camera sits
at elevation -tilt and azimuth pan, and the face box wraps the face points. Gains below 1 match
Pointing'04, where a subject turned the head to look at a marker on the wall, and heads turn less than the
marker's direction, most in tilt (see the README's Sim-to-real section for what has been measured).

``random_studio`` varies, per series and deterministically from its seed, what a photo of that session looks
like: the lamps (how many, where, colour, intensity) and the wall behind the head (its grey, tint and a
speckle texture). ``brow_gain`` and ``nose_gain`` change the features that read most differently from real
faces at 64x64. ``texture`` (a strength in [0, 1]; 0, the default, is off) puts procedural skin and hair
textures on the head (``texture.py``); a capture with it off has the key it had before the field existed.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..grid import PANS
from .head import HeadParams

PITCH_FRAMES = ("world", "head")


@dataclass(frozen=True)
class Capture:
    tilt_gain: float = 1.0   # head rotation in tilt per degree of label
    pan_gain: float = 1.0    # and in pan
    box_scale: float = 1.0   # face box size relative to the box round the face points
    random_studio: bool = False  # the session's lamps, wall and textures drawn from its seed
    brow_gain: float = 1.0   # brows this many times thicker (and darker above 1): real brows read strongly
    nose_gain: float = 1.0   # the nose stands out of the face this many times as far
    box_shift: float = 0.0   # the box centre moves by this many face widths times -sin(pan)
    box_raise: float = 0.0   # and up by this many box heights
    texture: float = 0.0     # strength of the skin and hair textures; 0 is flat colours
    tilt_curve: tuple = ()   # head tilt at labels 15, 30, 60 (degrees; mirrored below 0), in place of tilt_gain
    head_pitch: float = 0.0  # degrees the head at rest is seen from below: label tilt 0 is shot at this tilt
    pitch_frame: str = "world"  # the pitch lowers the camera ("world") or turns the head chin up ("head")
    pan_pitch: tuple = ()    # world-frame pitch added at each grid pan (PANS order; linear between them)

    def __post_init__(self):
        for name in ("tilt_gain", "pan_gain", "box_scale", "brow_gain", "nose_gain"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not 0.1 <= value <= 2.0:
                raise ValueError(f"Capture.{name} must be a number in [0.1, 2.0], got {value!r}")
        for name in ("box_shift", "box_raise"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not -0.5 <= value <= 0.5:
                raise ValueError(f"Capture.{name} must be a number in [-0.5, 0.5], got {value!r}")
        value = self.texture
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
            raise ValueError(f"Capture.texture must be a number in [0, 1] (0 is off), got {value!r}")
        object.__setattr__(self, "texture", float(value))  # 1 and 1.0: one capture, one key
        curve = self.tilt_curve
        ok = isinstance(curve, (tuple, list)) and len(curve) in (0, 3) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in curve)
        if not ok or (curve and not 0 < curve[0] < curve[1] < curve[2] <= 90):
            raise ValueError("Capture.tilt_curve must be () or the head tilts at labels 15, 30 and 60, increasing "
                             f"in (0, 90] degrees, got {curve!r}")
        object.__setattr__(self, "tilt_curve", tuple(float(v) for v in curve))
        value = self.head_pitch
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not -30.0 <= value <= 30.0:
            raise ValueError(f"Capture.head_pitch must be a number of degrees in [-30, 30], got {value!r}")
        object.__setattr__(self, "head_pitch", float(value))
        offsets = self.pan_pitch
        if not isinstance(offsets, (tuple, list)) or len(offsets) not in (0, len(PANS)) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and -45.0 <= v <= 45.0 for v in offsets):
            raise ValueError(f"Capture.pan_pitch must be () or {len(PANS)} pitches in [-45, 45] degrees, one per "
                             f"grid pan {PANS[0]}..{PANS[-1]}, got {offsets!r}")
        object.__setattr__(self, "pan_pitch", tuple(float(v) for v in offsets))
        if self.pitch_frame not in PITCH_FRAMES:
            raise ValueError(f"Capture.pitch_frame must be one of {PITCH_FRAMES}, got {self.pitch_frame!r}")
        if not self.head_pitch:
            object.__setattr__(self, "pitch_frame", "world")  # no pitch turns nothing: one capture, one key

    def angles(self, tilt: float, pan: float) -> tuple[float, float]:
        """The geometric pose (camera elevation -tilt, azimuth pan) at which the head is seen for label
        (tilt, pan), the world-frame pitches (``head_pitch``, and ``pan_pitch`` at this pan) in it; a pitch in
        the head's frame is not in it (:meth:`head_rotation`)."""
        pitch = self.head_pitch if self.pitch_frame == "world" else 0.0
        if self.pan_pitch:
            pitch += float(np.interp(pan, PANS, self.pan_pitch))
        if not self.tilt_curve:
            return self.tilt_gain * tilt + pitch, self.pan_gain * pan
        knots = np.array([0.0, 15.0, 30.0, 60.0])
        head = np.array((0.0,) + self.tilt_curve)
        a = abs(tilt)
        # beyond 60 (the tilts of +-90 that no HPID pose series holds) the last segment goes on
        t = np.interp(a, knots, head) if a <= 60 else head[3] + (a - 60) * (head[3] - head[2]) / 30
        return float(np.copysign(t, tilt)) + pitch, self.pan_gain * pan

    def head_rotation(self) -> np.ndarray:
        """The rotation taking a camera placed at :meth:`angles` into the frame of a head pitched chin up by
        ``head_pitch`` about its ear-to-ear axis (the identity unless ``pitch_frame`` is "head"). Facing the
        camera (pan 0) this is the world-frame pitch; at profile it rolls the face in the image instead of
        showing it from below."""
        if self.pitch_frame == "world" or not self.head_pitch:
            return np.eye(3)
        c, s = np.cos(np.radians(self.head_pitch)), np.sin(np.radians(self.head_pitch))
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])

    def head(self, params: HeadParams) -> HeadParams:
        """The head as this capture shows it (the default: unchanged)."""
        if self.brow_gain == 1.0 and self.nose_gain == 1.0:
            return params
        darker = min(1.0, 1.0 / self.brow_gain)
        return replace(params, brow_thickness=params.brow_thickness * self.brow_gain,
                       brow_colour=tuple(c * darker for c in params.brow_colour),
                       nose_depth=params.nose_depth * self.nose_gain)

    @property
    def is_default(self) -> bool:
        return self == Capture()

    def key(self) -> str:
        """A short stable name for cache folders."""
        fields = asdict(self)
        fields["randomize"] = fields.pop("random_studio")  # its name when the cache keys were first made
        if not self.texture:
            del fields["texture"]  # off: the key every capture had before textures
        if not self.tilt_curve:
            del fields["tilt_curve"]  # and before the tilt curve
        if not self.head_pitch:
            del fields["head_pitch"]  # and before the head's pitch at rest
        if self.pitch_frame == "world":
            del fields["pitch_frame"]  # and before the pitch could turn the head
        if not self.pan_pitch:
            del fields["pan_pitch"]  # and before a pitch per pan
        return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:10]


DEFAULT_CAPTURE = Capture()
