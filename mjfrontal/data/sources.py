"""Choosing the face data set: an explicit FaceSet, an HPID path, or $MJFRONTAL_HPID."""
from __future__ import annotations

import os

from .faceset import FaceSet
from .hpid import ENV_VAR, HPIDError, load_hpid, resolve_path


def load_faces(faces: FaceSet | None = None, hpid: str | os.PathLike | None = None,
               cache_dir: str | os.PathLike | None = None, progress: bool = True) -> FaceSet:
    if faces is not None:
        return faces
    path = resolve_path(hpid)
    if path is None:
        raise HPIDError(f"no face data: pass hpid=PATH (the HPID folder) or set ${ENV_VAR}")
    return load_hpid(path, cache_dir=cache_dir, progress=progress)
