"""The procedural heads as a head model (:class:`mjfrontal.data.heads.HeadModel`): one ``HeadParams`` per series."""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..head_detail import HEAD_DETAIL, check_head_detail
from .head import HeadParams
from .mjcf import add_head, face_box_centres
from .studio import BACKGROUND


@dataclass(frozen=True)
class ProceduralHeads:
    """Series ``s`` is the procedural head ``params[s]``, as the studio photographed it for the face images, drawn
    at the level of detail ``detail`` (a key of :data:`~mjfrontal.data.head_detail.HEAD_DETAILS`; the studio's
    photographs are "full"). The face boxes are the full heads' at every level, so the camera aims alike."""

    params: tuple[HeadParams, ...]
    background: tuple[float, float, float] = BACKGROUND  # the studio's wall
    detail: str = HEAD_DETAIL

    def __post_init__(self):
        check_head_detail(self.detail)

    def __len__(self) -> int:
        return len(self.params)

    def add(self, series: int, spec: mujoco.MjSpec, body: mujoco.MjsBody, prefix: str, group: int) -> None:
        add_head(body, spec, self.params[series], prefix=prefix, group=group, neck=False,
                 detail=check_head_detail(self.detail))

    def face_centres(self) -> np.ndarray:
        return face_box_centres(self.params)
