"""Where the 64 x 64 observation's crop comes from, the names every backend and data set use.

``crop``: ``"annotated"`` (the oracle: the HPID's annotated face box; the flown camera centred and zoomed on the
face) or ``"detector"`` (a face detector's box on the whole frame, :mod:`.detector`): the lookup backend replays
the HPID's detector crops (:mod:`.detected`, ``load_hpid(crop="detector")``), the mujoco backend runs the
detector on the drone camera's wide frame (:mod:`mjfrontal.envs.crop`).

``fallback``, where the detector finds no face: ``"keep"`` crops the tracker's last box at its place in this frame
(flown: the last box found in the episode; a data set's still frames: the box of the nearest pose of the series
where one was found, the pose the drone would come from), blank until one is found; ``"blank"`` gives an all-zero
crop.
"""
from __future__ import annotations

CROPS = ("annotated", "detector")
FALLBACKS = ("keep", "blank")


def check_crop(crop: str, fallback: str = "keep") -> None:
    """ValueError naming the value unless ``crop`` is one of CROPS and ``fallback`` one of FALLBACKS."""
    if crop not in CROPS:
        raise ValueError(f"crop must be one of {CROPS}, got {crop!r}")
    if fallback not in FALLBACKS:
        raise ValueError(f"fallback must be one of {FALLBACKS}, got {fallback!r}")
