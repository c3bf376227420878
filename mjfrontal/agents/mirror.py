"""The mirror average of a Q-network (rule 24-9, docs/sim2real-recipe.md): the mean of its Q-values for the
frame and, its left and right moves swapped, for the frame mirrored left to right.

The task is mirror-symmetric: a head at pan p, mirrored, is a head at pan -p, and the move that lowers the pan
in the mirror raises it in the world. The averaged network is exactly so: its Q-values for a mirrored frame
are its Q-values for the frame, left and right swapped.
"""
from __future__ import annotations

import torch

from ..envs.frontal_shot import ACTIONS

# each action's mirror image: the action of the same tilt step and the opposite pan step
MIRRORED_ACTIONS = tuple(next(j for j, (_, t, p) in enumerate(ACTIONS) if (t, p) == (tilt, -pan))
                         for _, tilt, pan in ACTIONS)


class MirrorAverage(torch.nn.Module):
    """``net``'s mirror average: (N, C, H, W) frames -> (N, len(ACTIONS)) Q-values."""

    def __init__(self, net: torch.nn.Module):
        super().__init__()
        self.net = net
        self.swap = list(MIRRORED_ACTIONS)  # once, not per frame

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        both = self.net(torch.cat([x, x.flip(-1)]))
        plain, mirrored = both[: len(x)], both[len(x):]
        return 0.5 * (plain + mirrored[:, self.swap])
