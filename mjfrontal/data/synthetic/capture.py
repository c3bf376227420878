"""How the studio photographs a head for a pose label: the capture geometry and the session's randomisation.

The default ``Capture()`` is the geometric one the built-in heads were always rendered with: the camera sits
at elevation -tilt and azimuth pan, and the face box wraps the face points. ``HPID_CAPTURE`` is that studio
matched to Pointing'04, where a subject turned the head to look at a marker on the wall: heads turn less than
the marker's direction, most in tilt, so a label maps to a smaller head rotation. Its gains were calibrated on
the real *train* persons 1-10 only (see the README's Sim-to-real section for how).

``randomize`` varies, per series and deterministically from its seed, what a photo of that session looks
like: the lamps (how many, where, colour, intensity), the wall behind the head (its grey, tint and a
noise texture), and a skin and hair texture of procedural noise.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Capture:
    tilt_gain: float = 1.0   # head rotation in tilt per degree of label
    pan_gain: float = 1.0    # and in pan
    box_scale: float = 1.0   # face box size relative to the box round the face points
    randomize: bool = False  # the session's lamps, wall and textures drawn from its seed

    def __post_init__(self):
        for name in ("tilt_gain", "pan_gain", "box_scale"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not 0.1 <= value <= 2.0:
                raise ValueError(f"Capture.{name} must be a number in [0.1, 2.0], got {value!r}")

    def angles(self, tilt: float, pan: float) -> tuple[float, float]:
        """The geometric (elevation-free) pose at which the head is seen for label (tilt, pan)."""
        return self.tilt_gain * tilt, self.pan_gain * pan

    @property
    def is_default(self) -> bool:
        return self == Capture()

    def key(self) -> str:
        """A short stable name for cache folders."""
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:10]


DEFAULT_CAPTURE = Capture()
