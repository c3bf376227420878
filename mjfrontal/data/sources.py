"""Choosing the face data set: an explicit FaceSet, the real HPID, or the built-in procedural heads."""
from __future__ import annotations

import os
from pathlib import Path

from .cache import cache_root
from .faceset import FaceSet
from .hpid import HPIDError, load_hpid, resolve_path

DATASETS = ("hpid", "synthetic", "sim2real")


def load_faces(faces: FaceSet | None = None, hpid: str | os.PathLike | None = None, dataset: str | None = None,
               cache_dir: str | os.PathLike | None = None, progress: bool = True) -> FaceSet:
    """The faces to use: ``faces`` if given; else ``dataset`` ("hpid": the folder ``hpid`` or $MJFRONTAL_HPID;
    "synthetic": the procedural heads; "sim2real": the sim-to-real training set of
    :mod:`mjfrontal.data.sim2real`); with no dataset named, the HPID when a path is configured, else the
    procedural heads, so a fresh machine runs everything."""
    if faces is not None:
        return faces
    if dataset not in (None, *DATASETS):
        raise ValueError(f"dataset must be one of {DATASETS}, got {dataset!r}")
    path = resolve_path(hpid)
    if dataset == "hpid" or (dataset is None and path is not None):
        if path is None:
            raise HPIDError("dataset='hpid' needs a path: pass hpid=PATH (the HPID folder) or set $MJFRONTAL_HPID")
        return load_hpid(path, cache_dir=cache_dir, progress=progress)
    if dataset == "sim2real":
        from .sim2real import sim2real_faces

        return sim2real_faces(cache_dir=cache_dir, workers=1, progress=progress)
    from .synthetic.dataset import load_synthetic  # MuJoCo rendering: only when asked for

    return load_synthetic(cache_dir=cache_dir, progress=progress)


def layout_folder(faces, cache_dir=None) -> Path:
    """The HPID-layout folder a FaceSet was read from: the HPID's own, or the built-in procedural heads' export
    in the cache (``load_synthetic``'s default folder)."""
    if faces.heads is None:
        return Path(faces.source)
    from .synthetic.dataset import PERSONS, SEED, VERSION  # MuJoCo rendering: only when asked for

    folder = cache_root(cache_dir) / f"synthetic-v{VERSION}-p{PERSONS}-s{SEED}"
    if faces.n_series != 2 * PERSONS or not folder.is_dir():
        raise ValueError(f"{faces.source}: the detector crops need the HPID-layout folder of these heads; only the "
                         f"built-in set's export ({folder}) is known")
    return folder
