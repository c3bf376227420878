"""Procedural skin and hair textures for the heads, and the texture coordinates that put them on a mesh.

A texture is an RGB uint8 image over a spherical (azimuth, elevation) map about the head centre: column u runs
round the head from the back (u = 0 and 1, the seam) through the face (u = 0.5), row v from below the chin
(v = 0, the image's first row) to the crown (v = 1). It is the part's flat colour times a modulation
``1 + strength * m`` whose noise has mean zero, so the part keeps its colour on average:

- skin: a few octaves of value noise (blotches), a fine grain (pores), redder cheeks and nose, darker under
  the eyes;
- hair: streaks along the meridians (strands from the crown down) and a slow sheen.

Everything is drawn from ``numpy.random.default_rng([seed, ...])``: the same head seed gives the same pixels.
"""
from __future__ import annotations

import cv2
import numpy as np

from .head import HeadParams

SIZE = (256, 512)  # rows (elevation), columns (azimuth): about a texel per rendered pixel at the studio's scale


def fbm(rng: np.random.Generator, shape: tuple[int, int], cells: tuple[int, int], octaves: int) -> np.ndarray:
    """Value noise summed over ``octaves`` (each twice as fine, half as strong), periodic along the columns;
    mean 0, standard deviation 1."""
    h, w = shape
    out = np.zeros(shape)
    for o in range(octaves):
        ch, cw = cells[0] * 2 ** o, cells[1] * 2 ** o
        grid = rng.uniform(-1, 1, (ch, cw)).astype(np.float32)
        # three periods side by side, resized, the middle one kept: the result wraps round the seam exactly
        wide = cv2.resize(np.tile(grid, (1, 3)), (3 * w, h), interpolation=cv2.INTER_CUBIC)
        out += 0.5 ** o * wide[:, w:2 * w]
    return (out - out.mean()) / out.std()


def _angles(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (0 at the face, +-pi at the back) and elevation of each texel's centre, radians."""
    h, w = shape
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    return np.meshgrid(2 * np.pi * u - np.pi, np.pi * v - np.pi / 2, indexing="xy")


def _blob(az, el, az0, el0, width) -> np.ndarray:
    return np.exp(-((az - az0) ** 2 + (el - el0) ** 2) / (2 * width ** 2))


def skin_texture(p: HeadParams, strength: float, shape: tuple[int, int] = SIZE) -> np.ndarray:
    """(rows, columns, 3) uint8: the skin of head ``p`` with its texture at ``strength`` (0 is flat)."""
    rng = np.random.default_rng([p.seed, 71])
    blotch = fbm(rng, shape, (10, 20), 3)
    flush = np.maximum(fbm(rng, shape, (6, 12), 3), 0)  # patches of redder skin
    grain = fbm(rng, shape, (64, 128), 2)
    az, el = _angles(shape)
    r = 0.09  # about the head's radius: front coordinates to angles
    eye = np.arctan2(p.eye_height, r)
    spacing = p.eye_spacing / r
    red = sum(_blob(az, el, side * 0.55, eye - 0.28, 0.17) for side in (-1, 1))  # cheeks
    red = red + 0.7 * _blob(az, el, 0.0, np.arctan2(p.eye_height - p.nose_length, r), 0.07)  # nose tip
    under_eye = sum(_blob(az, el, side * spacing, eye - 0.12, 0.06) for side in (-1, 1))
    m = np.zeros(shape + (3,))
    m += (0.055 * blotch + 0.03 * grain - 0.07 * under_eye)[..., None]
    m += (0.04 * flush + 0.07 * red)[..., None] * np.array([1.0, -0.3, -0.35])
    return _image(p.skin, m, strength)


def hair_texture(p: HeadParams, strength: float, shape: tuple[int, int] = SIZE) -> np.ndarray:
    """(rows, columns, 3) uint8: the hair of head ``p`` with its texture at ``strength`` (0 is flat)."""
    rng = np.random.default_rng([p.seed, 72])
    curly = p.hair_style == "curly"
    strands = fbm(rng, shape, (6, 96) if not curly else (24, 48), 3)  # long along the meridians, fine across
    fine = fbm(rng, shape, (16, 256), 1)
    sheen = fbm(rng, shape, (3, 6), 2)
    m = (0.16 * strands + 0.08 * fine + 0.07 * sheen)[..., None] * np.ones(3)
    return _image(p.hair_colour, m, strength)


def _image(colour, m: np.ndarray, strength: float) -> np.ndarray:
    rgb = np.asarray(colour, float) * (1 + strength * m)
    return np.round(255 * np.clip(rgb, 0, 1)).astype(np.uint8)


def spherical_uv(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Texture coordinates (k, 2) float32 of a head-frame mesh and, per face corner, the index (m, 3) int32
    of its coordinate. Faces across the seam at the back use copies with u + 1 (the texture repeats), so no
    face spans the whole map."""
    x, y, z = np.asarray(vertices, float).T
    u = np.arctan2(y, x) / (2 * np.pi) + 0.5  # the face at 0.5, the seam at the back
    u = np.where(u >= 1, u - 1, u)
    v = (np.arctan2(z, np.hypot(x, y)) + np.pi / 2) / np.pi
    faces = np.asarray(faces, np.int64)
    fu = u[faces]
    across = (fu.max(1) - fu.min(1)) > 0.5
    corner = across[:, None] & (fu < 0.5)
    index = faces.copy()
    wrapped = np.unique(faces[corner])
    n = len(u)
    index[corner] = n + np.searchsorted(wrapped, faces[corner])
    uv = np.concatenate([np.stack([u, v], 1), np.stack([u[wrapped] + 1, v[wrapped]], 1)])
    return uv.astype(np.float32), index.astype(np.int32)
