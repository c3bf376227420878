"""Reading the Head Pose Image Database (Pointing'04, Gourier et al. 2004) into a FaceSet, decoded once into the
cache: the annotated crops (the authors' own) or the face detector's (:mod:`.detected`). Its folder layout, its
annotation files, its JPEGs and the authors' crop are :mod:`.hpid_files`' (re-exported here).
"""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
from tqdm.auto import tqdm

from .cache import cache_root, load_or_build
from .crops import check_crop
from .detected import detect_hpid
from .faceset import FaceSet
from .grid import OBS_SIZE, POSES
from .hpid_files import (
    ENV_VAR,
    FORMAT_VERSION,
    VIEW_SIZE,
    HPIDError,
    crop_face,
    read_box,
    read_jpeg,
    resolve_path,
    scan,
    source_key,
)

__all__ = ["ENV_VAR", "FORMAT_VERSION", "VIEW_SIZE", "HPIDError", "crop_face", "load_hpid", "read_box", "read_jpeg",
           "resolve_path", "scan", "source_key"]


def load_hpid(path: str | os.PathLike | None = None, cache_dir: str | os.PathLike | None = None,
              progress: bool = True, crop: str = "annotated", fallback: str = "keep") -> FaceSet:
    """Load the HPID at ``path`` (or $MJFRONTAL_HPID), decoding it once into the cache. ``crop``: the crops of
    the annotated face boxes (the paper's), or ``"detector"``: of the face detector's box on each full frame,
    with the ``fallback`` rule where it finds no face (:mod:`.detected`)."""
    check_crop(crop, fallback)
    root = resolve_path(path)
    if root is None:
        raise HPIDError(f"no HPID path given: pass one or set ${ENV_VAR} to the folder holding Person01..")
    files = scan(root)
    if crop == "detector":
        crops = detect_hpid(files, source_key(files), cache_dir, progress).crops(fallback)
        views = load_hpid(root, cache_dir, progress).views
        return FaceSet(crops=crops, views=views, source=f"{root} (detector crops, fallback {fallback})")
    key = source_key(files)
    entry_dir = cache_root(cache_dir) / f"hpid-{key}"

    def build():
        crops, views = _decode(files, progress)
        return ({"crops": crops, "views": views},
                {"source": str(root), "format": FORMAT_VERSION, "n_series": len(files)})

    arrays, _ = load_or_build(entry_dir, ("crops", "views"), build)
    return FaceSet(crops=arrays["crops"], views=arrays["views"], source=str(root))


def _decode(files: list[list[Path]], progress: bool) -> tuple[np.ndarray, np.ndarray]:
    crops = np.empty((len(files), len(POSES), OBS_SIZE, OBS_SIZE, 3), np.uint8)
    views = np.empty((len(files), len(POSES), VIEW_SIZE, VIEW_SIZE, 3), np.uint8)
    jobs = [(s, i, path) for s, paths in enumerate(files) for i, path in enumerate(paths)]
    for s, i, path in tqdm(jobs, desc="decoding HPID", unit="img", disable=not progress):
        image = read_jpeg(path)
        crop = crop_face(image, read_box(path.with_suffix(".txt")), where=path)
        crops[s, i] = cv2.cvtColor(crop, cv2.COLOR_BGR2RGB)
        views[s, i] = cv2.cvtColor(cv2.resize(image, (VIEW_SIZE, VIEW_SIZE)), cv2.COLOR_BGR2RGB)
    return crops, views
