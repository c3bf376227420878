"""A moving subject: the head turns during the episode, and the agent must keep the frontal view.

The head's pose (head tilt, head pan) is the orbit pose from which it is seen frontally: the head frame is the
orbit frame turned by Rz(head pan) Ry(head tilt). The relative pose the camera sees (the task's tilt and pan)
is the drone's orbit pose expressed in the turned head frame; with a still head (0, 0) the two are the same.
"""
from __future__ import annotations

import math

import numpy as np

KINDS = ("turn", "random_walk")


def relative_pose(tilt: float, pan: float, head_tilt: float, head_pan: float) -> tuple[float, float]:
    """The (tilt, pan) at which a head turned to (head_tilt, head_pan) is seen from the orbit pose (tilt, pan).

    For a head that only pans this is (tilt, pan - head_pan); for one that only tilts, seen from pan 0, it is
    (tilt - head_tilt, 0). Degrees."""
    if head_tilt == 0.0 and head_pan == 0.0:
        return float(tilt), float(pan)
    e, p = math.radians(-tilt), math.radians(pan - head_pan)  # Rz(-head_pan) applied
    x, y, z = math.cos(e) * math.cos(p), math.cos(e) * math.sin(p), math.sin(e)
    a = math.radians(head_tilt)  # then Ry(head_tilt)^T
    x, z = math.cos(a) * x - math.sin(a) * z, math.sin(a) * x + math.cos(a) * z
    return -math.degrees(math.atan2(z, math.hypot(x, y))), math.degrees(math.atan2(y, x))


class HeadMotion:
    """How the head turns, one update per env step; driven by the env's seeded generator (deterministic).

    ``turn``: the head pans at ``speed`` degrees per step, back and forth between -pan_limit and +pan_limit,
    in a random first direction (a person looking around). ``random_walk``: the head moves ``speed`` degrees
    per step in (tilt, pan) along a heading that wanders (a normal turn of ``wander`` radians per step),
    reflected at the limits. Both start from (0, 0).
    """

    def __init__(self, kind: str, speed: float, tilt_limit: float = 20.0, pan_limit: float = 45.0,
                 wander: float = 0.5):
        if kind not in KINDS:
            raise ValueError(f"head_motion must be one of {KINDS} or None, got {kind!r}")
        values = {"head_speed": speed, "tilt_limit": tilt_limit, "pan_limit": pan_limit, "wander": wander}
        bad = {k: v for k, v in values.items() if not (math.isfinite(v) and v >= 0)}
        if bad or not 0 < pan_limit <= 90 or not 0 <= tilt_limit <= 60:
            raise ValueError(f"head motion: speed and wander must be finite and >= 0, pan_limit in (0, 90], "
                             f"tilt_limit in [0, 60] (degrees), got {values}")
        self.kind, self.speed, self.wander = kind, float(speed), float(wander)
        self.limits = (float(tilt_limit), float(pan_limit))
        self.tilt = self.pan = 0.0
        self._heading = 0.0

    def reset(self, rng: np.random.Generator) -> tuple[float, float]:
        self.tilt = self.pan = 0.0
        if self.kind == "turn":
            self._heading = math.pi / 2 if rng.random() < 0.5 else -math.pi / 2
        else:
            self._heading = float(rng.uniform(-math.pi, math.pi))
        return self.tilt, self.pan

    def step(self, rng: np.random.Generator) -> tuple[float, float]:
        if self.kind == "random_walk":
            self._heading += float(rng.normal(0.0, self.wander))
        tilt = self.tilt + self.speed * math.cos(self._heading) * (self.kind == "random_walk")
        pan = self.pan + self.speed * math.sin(self._heading)
        tilt, flip_t = _reflect(tilt, self.limits[0])
        pan, flip_p = _reflect(pan, self.limits[1])
        if flip_t:
            self._heading = math.pi - self._heading
        if flip_p:
            self._heading = -self._heading
        self.tilt, self.pan = tilt, pan
        return tilt, pan


def _reflect(x: float, limit: float) -> tuple[float, bool]:
    if x > limit:
        return max(2 * limit - x, -limit), True
    if x < -limit:
        return min(-2 * limit - x, limit), True
    return x, False
