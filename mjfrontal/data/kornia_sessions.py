"""Image-space domain randomisation of a FaceSet (kornia), for training on the procedural heads and flying at
real faces.

``kornia_sessions(faces, series, sessions)`` makes ``sessions`` randomised copies of every listed series:
a new FaceSet whose series are those copies, as if each head had been photographed that many more times
under other lamps, cameras and sensors. Every crop gets its own draw of one kornia pipeline on float RGB in
[0, 1]: colour (brightness, contrast, saturation, hue, grey), procedural plasma shading (skin texture and
uneven light), the camera's roll, offset and scale (which also covers another face-box convention), blur and
sensor noise. The copies are made once, up front: the pipeline is too slow for the training loop on a CPU
(docs/sim2real.md), and made once it costs nothing per step. The same seed gives the same crops, bit for bit.
"""
from __future__ import annotations

import kornia.augmentation as K
import numpy as np
import torch
from tqdm.auto import tqdm

from .faceset import FaceSet

CHUNK = 512  # crops per kornia call: large enough to amortise its per-call cost


def sim2real_pipeline(strength: float = 1.0) -> torch.nn.Module:
    """The kornia pipeline on (N, 3, H, W) float RGB in [0, 1]; ``strength`` scales every range."""
    s = float(strength)
    if not 0.0 < s <= 2.0:
        raise ValueError(f"randomisation strength must be in (0, 2], got {strength!r}")
    return K.AugmentationSequential(
        K.ColorJitter(brightness=0.35 * s, contrast=0.45 * s, saturation=min(0.7 * s, 1.0), hue=0.06 * s, p=0.9),
        K.RandomGrayscale(p=0.15 * s),
        K.RandomPlasmaShadow(roughness=(0.1, 0.6), shade_intensity=(-0.35 * s, 0.0), shade_quantity=(0.0, 0.5),
                             p=0.4),
        K.RandomAffine(degrees=8.0 * s, translate=(0.07 * s, 0.07 * s), scale=(1 - 0.12 * s, 1 + 0.12 * s),
                       padding_mode="border", p=0.9),
        K.RandomGaussianBlur((5, 5), sigma=(0.1, 1.3), p=0.5),
        K.RandomGaussianNoise(std=0.03 * s, p=0.5),
    )


def kornia_crops(crops: np.ndarray, strength: float = 1.0, seed: int = 0, progress: bool = False) -> np.ndarray:
    """Randomised copies of ``crops`` (any leading shape, then 64x64x3 uint8 RGB), the same shape."""
    flat = np.ascontiguousarray(crops).reshape(-1, *crops.shape[-3:])
    out = np.empty_like(flat)
    pipeline = sim2real_pipeline(strength)
    with torch.random.fork_rng(devices=[]):  # kornia draws from torch's global generator
        torch.manual_seed(seed)
        for start in tqdm(range(0, len(flat), CHUNK), desc="randomising crops", unit="chunk", disable=not progress):
            x = torch.from_numpy(flat[start:start + CHUNK]).permute(0, 3, 1, 2).to(torch.float32) / 255.0
            y = pipeline(x).clamp_(0.0, 1.0).mul_(255.0).round_().to(torch.uint8)
            out[start:start + CHUNK] = y.permute(0, 2, 3, 1).numpy()
    return out.reshape(crops.shape)


def kornia_sessions(faces: FaceSet, series: tuple[int, ...], sessions: int, strength: float = 1.0,
                     seed: int = 0, keep_original: bool = True, progress: bool = True) -> FaceSet:
    """A FaceSet of ``sessions`` randomised copies of each of ``series`` (after the originals, if kept).

    Series are ordered copy-major: copy k of series ``series[i]`` is series ``k * len(series) + i``. A copy's
    views are its crops (a full frame is not randomised); heads are dropped (a copy is an image set)."""
    if isinstance(sessions, bool) or not isinstance(sessions, int) or sessions < 1:
        raise ValueError(f"sessions must be an int >= 1, got {sessions!r}")
    idx = list(series)
    base = faces.crops[idx]
    copies = [np.asarray(base)] if keep_original else []
    copies += [kornia_crops(base, strength, seed=seed * 1000 + k, progress=progress) for k in range(sessions)]
    crops = np.concatenate(copies)
    return FaceSet(crops=crops, views=crops, source=f"{faces.source}, {sessions} randomised sessions "
                                                    f"(strength {strength}, seed {seed})")
