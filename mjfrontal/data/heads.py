"""Head models: the 3D heads, one per series, that the MuJoCo sim can fly around instead of the face billboard.

The sim (``mjfrontal.sim.scene``) shows a series either as the billboard of its face images (any FaceSet) or,
when a FaceSet has ``heads``, as that series' 3D head, seen at the drone's exact pose. All the sim asks of a
kind of head is :class:`HeadModel`: put series ``s``'s head on a body, say where the faces' boxes are centred
(the camera's target) and the colour of the wall the faces were shot against. A new kind of head (a
photo-textured one, say) is one module with a class of these three members; the procedural heads
(:class:`mjfrontal.data.synthetic.procedural.ProceduralHeads`) are one.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from .head_detail import HEAD_DETAIL, check_head_detail

if TYPE_CHECKING:
    import mujoco


@runtime_checkable
class HeadModel(Protocol):
    """The heads of a face set's series, as the sim builds and frames them.

    Frames: the head frame has its origin at the head centre, the face along +x and +z up (the frame of the
    scene's head body). Heads are visual only: no collisions, lights, cameras or neck (the scene has its own)."""

    background: tuple[float, float, float]  # RGB of the plain wall behind the heads (as in their face images)

    def __len__(self) -> int:
        """The number of series."""

    def add(self, series: int, spec: mujoco.MjSpec, body: mujoco.MjsBody, prefix: str, group: int) -> None:
        """Add series ``series``'s head to ``body`` of ``spec``: every asset and geom named ``prefix + ...``,
        every geom in geom group ``group``."""

    def face_centres(self) -> np.ndarray:
        """(n_series, 3) float64: the centre of each series' face box (brow to chin, cheek to cheek) in the head
        frame."""


def head_model(heads, detail: str | None = None) -> HeadModel | None:
    """``heads`` as a HeadModel: None, a HeadModel, or a sequence of procedural ``HeadParams`` (as a FaceSet
    of the built-in heads holds them), else a ValueError naming what was expected. ``detail`` (a key of
    :data:`HEAD_DETAILS`) sets the procedural heads' level of detail (None:
    their default); another kind of head draws itself as it does."""
    from .synthetic.procedural import ProceduralHeads

    if detail is not None:
        check_head_detail(detail)
    if isinstance(heads, ProceduralHeads):
        return heads if detail is None else dataclasses.replace(heads, detail=detail)
    if heads is None or isinstance(heads, HeadModel):
        return heads
    if isinstance(heads, Sequence) and not isinstance(heads, (str, bytes)):
        from .synthetic.head import HeadParams

        bad = [i for i, h in enumerate(heads) if not isinstance(h, HeadParams)]
        if heads and not bad:
            return ProceduralHeads(tuple(heads), detail=detail or HEAD_DETAIL)
        if bad:
            raise ValueError(f"heads[{bad[0]}] is a {type(heads[bad[0]]).__name__}, expected a HeadParams")
    raise ValueError(f"heads must be a HeadModel (mjfrontal.data.heads) or a non-empty sequence of HeadParams, "
                     f"got {type(heads).__name__}")
