"""Domain randomisation of the live heads' render: one episode's look, drawn once at reset, and its per-frame
image effects.

A :class:`Look` holds everything the renderer changes for one episode (``FaceRenderer.set_look``): the lamps
(the drone's headlight dimmed or brightened and tinted, plus 0-2 directional lamps fixed to the camera, as the
HPID's studio lamps stood by the camera), the head's skin, hair and specular shine, the wall behind the head
(grey, tint and a speckle texture), the camera's roll, aim offset and zoom, and the frame's colour response,
blur, sensor noise and JPEG. The draw's ranges at ``strength`` 1 were chosen by eye to span the real HPID's
studio crops (its exposure runs from dim to blown-out white, its walls from grey to white); ``strength``
in (0, 1] scales every deviation from the plain live render towards none. The frame's noise has a generator of
its own, seeded by the draw, so an episode's frames are the same for the same draw whatever else runs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

WALL_SHAPE = (96, 16, 3)  # the live wall's skybox texture (scene._add_live_view): 6 faces of 16 x 16, RGB


@dataclass(frozen=True, eq=False)
class Look:
    headlight: np.ndarray      # (2, 3): the headlight's ambient and diffuse RGB
    lamps: tuple               # ((dir in the camera frame (3,), diffuse RGB (3,), specular), ...)
    skin: np.ndarray           # (3,) RGB gain of the skin and lips materials
    hair: np.ndarray           # (3,) RGB gain of the hair, brow and beard materials
    shine: float               # gain of every head material's specular
    wall: np.ndarray           # WALL_SHAPE uint8: the wall's skybox texture
    camera: np.ndarray         # (3, 3): the camera frame turned by roll and aim offset, in the camera frame
    fov_gain: float            # the field of view times this (zoom out > 1)
    lut: np.ndarray            # (256, 1, 3) uint8: the frame's per-channel colour response (gamma, white balance)
    blur: float                # Gaussian blur sigma in pixels (0: none)
    noise: float               # sensor noise sigma in grey levels (0: none)
    jpeg: int                  # JPEG quality (0: none)
    seed: int                  # the frame noise's generator

    def frames(self) -> LookFrames:
        """The per-frame effects of this look, their noise generator freshly seeded (once per episode)."""
        return LookFrames(self)


class LookFrames:
    """Applies a look's image effects to each (64, 64, 3) uint8 frame, in place where it can."""

    def __init__(self, look: Look):
        self.look, self.rng = look, np.random.default_rng(look.seed)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        look = self.look
        frame = cv2.LUT(frame, look.lut)
        if look.blur > 0:
            frame = cv2.GaussianBlur(frame, (0, 0), look.blur)
        if look.noise > 0:
            noisy = frame + self.rng.standard_normal(frame.shape, dtype=np.float32) * look.noise
            frame = np.clip(noisy, 0, 255, out=noisy).astype(np.uint8)
        if look.jpeg:
            ok, buf = cv2.imencode(".jpg", frame[..., ::-1], (cv2.IMWRITE_JPEG_QUALITY, look.jpeg))  # OpenCV: BGR
            frame = np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
        return frame


def _rotation(roll: float, yaw: float, pitch: float) -> np.ndarray:
    """Camera-frame rotation (x right, y up, z back): roll about z, then the aim turned by yaw and pitch (deg)."""
    r, y, p = (math.radians(a) for a in (roll, yaw, pitch))
    rz = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])
    ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    rx = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
    return ry @ rx @ rz


def _warm(rng: np.random.Generator, cool: float, warm: float) -> np.ndarray:
    """An RGB gain of colour temperature: warm (red up, blue down) by up to ``warm``, or cool by up to ``cool``."""
    w = rng.uniform(-cool, warm)
    return np.array([1 + w, 1.0, 1 - w])


def draw_look(rng: np.random.Generator, strength: float = 1.0) -> Look:
    """One episode's look, drawn from ``rng`` (the env's generator); ``strength`` in (0, 1] scales every
    deviation from the plain live render (the same number of draws whatever the strength)."""
    s = float(strength)

    def around(nominal, low, high):  # nominal moved towards a uniform draw in [low, high] by the strength
        return nominal + s * (rng.uniform(low, high) - nominal)

    level = around(1.0, 0.55, 1.6)  # the studio's exposure: the HPID runs from dim to blown out
    hl_tint = 1 + s * (_warm(rng, 0.04, 0.12) - 1)  # the HPID's lamps are warm
    headlight = np.array([[around(0.30, 0.12, 0.45)] * 3, [around(0.55, 0.25, 0.8)] * 3]) * level * hl_tint
    lamps = []
    for _ in range(int(rng.integers(0, 3))):
        az, el = math.radians(rng.uniform(-70, 70)), math.radians(rng.uniform(-20, 60))
        to_head = -np.array([-math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])
        colour = s * rng.uniform(0.1, 0.5) * level * _warm(rng, 0.04, 0.12)
        lamps.append((to_head, np.clip(colour, 0, 1), s * rng.uniform(0.0, 0.3)))
    skin = (1 + s * (_warm(rng, 0.04, 0.08) - 1)) * around(1.0, 0.75, 1.15)
    hair = np.full(3, around(1.0, 0.35, 1.6))
    shine = around(1.0, 0.2, 2.5)
    grey = around(0.84, 0.55, 1.0)
    wall_rgb = grey * (1 + s * rng.normal(0, 0.012, 3))  # grey to white, barely tinted, as the HPID's walls
    speckle = s * rng.uniform(0.0, 0.04)
    wall = np.clip(wall_rgb + speckle * rng.standard_normal(WALL_SHAPE[:2] + (1,)), 0, 1)
    camera = _rotation(s * rng.uniform(-8, 8), s * rng.uniform(-0.25, 0.25), s * rng.uniform(-0.25, 0.25))
    fov_gain = around(1.0, 0.9, 1.12)
    gamma = around(1.0, 0.75, 1.3)
    balance = 1 + s * rng.normal(0, 0.025, 3)
    ramp = np.arange(256) / 255.0
    lut = np.stack([255 * np.clip(b * ramp ** gamma, 0, 1) for b in balance], axis=-1)
    blur = s * rng.uniform(0.3, 1.1) if rng.random() < 0.6 else 0.0
    noise = s * rng.uniform(0.0, 6.0)
    jpeg = int(round(100 - s * (100 - rng.uniform(35, 95)))) if rng.random() < 0.6 else 0
    return Look(headlight=headlight, lamps=tuple(lamps), skin=skin, hair=hair, shine=float(shine),
                wall=np.round(255 * wall).astype(np.uint8), camera=camera, fov_gain=float(fov_gain),
                lut=np.round(lut).astype(np.uint8).reshape(256, 1, 3), blur=float(blur), noise=float(noise),
                jpeg=jpeg if jpeg < 100 else 0, seed=int(rng.integers(2**63)))
