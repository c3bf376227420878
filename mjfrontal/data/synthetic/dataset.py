"""The built-in data set: procedural heads exported once into the cache in the HPID layout, then read by the
HPID loader like the real database, so every HPID feature works on it."""
from __future__ import annotations

import os
from dataclasses import asdict

from ..cache import cache_root, ensure
from ..faceset import FaceSet
from ..grid import SERIES_PER_PERSON
from ..hpid import load_hpid
from .capture import DEFAULT_CAPTURE, Capture
from .export import export_hpid, person_subject
from .head import series_variant, subject

VERSION = 2  # bump when the heads or the studio change what an export looks like (2: trimesh meshes)
PERSONS = 15
SEED = 0


def series_heads(persons: int = PERSONS, seed: int = SEED) -> tuple:
    """The HeadParams of each series index of an export, as ``export_hpid`` rendered them."""
    return tuple(series_variant(subject(person_subject(p, seed)), s)
                 for p in range(1, persons + 1) for s in range(1, SERIES_PER_PERSON + 1))


def load_synthetic(persons: int = PERSONS, seed: int = SEED, cache_dir: str | os.PathLike | None = None,
                   progress: bool = True, capture: Capture = DEFAULT_CAPTURE, workers: int = 1,
                   crop: str = "annotated") -> FaceSet:
    """The procedural heads as a FaceSet; the first call renders them into the cache (a progress bar shows).
    ``crop``: the crops of the studio's face boxes, or ``"detector"``: of the face detector's box on each
    rendered frame (as :func:`~mjfrontal.data.hpid.load_hpid` crops the real HPID).

    ``workers`` > 1 renders in spawned processes (the caller then needs a ``__main__`` guard); the default
    renders in this process, which is safe inside any user script or vector-env worker."""
    if not isinstance(persons, int) or persons < 2:
        raise ValueError(f"persons must be an int >= 2 (a train and a test person), got {persons!r}")
    name = f"synthetic-v{VERSION}-p{persons}-s{seed}"
    if not capture.is_default:
        name += f"-c{capture.key()}"
    folder = cache_root(cache_dir) / name

    def render(tmp):
        export_hpid(tmp, persons=persons, seed=seed, progress=progress, workers=workers, capture=capture)
        return {"persons": persons, "seed": seed, "capture": asdict(capture)}

    # the export is a cache folder like the decoded arrays: every file's checksum recorded, checked on each
    # load, rendered again when damaged (concurrent renderers of one folder are safe)
    ensure(folder, render)
    faces = load_hpid(folder, cache_dir=cache_dir, progress=progress, crop=crop)
    # a calibrated capture maps labels to other head rotations: only the billboard of its crops is that
    # capture, so no live heads for it
    heads = series_heads(persons, seed) if capture.is_default and crop == "annotated" else None
    described = ("" if capture.is_default else f", capture {capture.key()}") + \
        ("" if crop == "annotated" else ", detector crops")
    return FaceSet(crops=faces.crops, views=faces.views,
                   source=f"synthetic heads ({persons} persons, seed {seed}{described})", heads=heads)
