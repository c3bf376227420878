"""Image augmentation inside the DQN update (the sim-to-real lever of DrQ and SVEA).

``RandomShift`` is DrQ's random shift (Kostrikov, Yarats & Fergus 2020): each observation padded by ``pad``
pixels, its border replicated, and cropped back to 64x64 at a random offset. The offsets are kornia's
``RandomCrop`` draws; the crop itself is a slice of the replicate-padded uint8 images, which gives kornia's crop
exactly without its float round trip and affine bookkeeping. The DQN applies it as SVEA does (Hansen, Su &
Wang 2021): only to the online network's Q estimate, while the double-Q target is computed on the clean next
observations (so the target cache stays valid).
"""
from __future__ import annotations

import kornia.augmentation as K
import torch
import torch.nn.functional as F


class RandomShift:
    """uint8 (N, C, H, W) observations -> the same, each shifted by up to ``pad`` pixels (torch's RNG)."""

    def __init__(self, pad: int = 4):
        if isinstance(pad, bool) or not isinstance(pad, int) or not 1 <= pad <= 16:
            raise ValueError(f"RandomShift pad must be an int in [1, 16] pixels, got {pad!r}")
        self.pad = pad
        self._crop: K.RandomCrop | None = None

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        h, w = obs.shape[-2:]
        if self._crop is None:
            self._crop = K.RandomCrop((h, w), padding=self.pad, padding_mode="replicate")
        corners = self._crop.forward_parameters(obs.shape)["src"][:, 0].long().tolist()  # x, y on the canvas
        canvas = F.pad(obs, (self.pad,) * 4, mode="replicate")
        return torch.stack([canvas[i, :, y:y + h, x:x + w] for i, (x, y) in enumerate(corners)])

    def __repr__(self) -> str:
        return f"RandomShift(pad={self.pad})"
