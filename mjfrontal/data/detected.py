"""The HPID's crops taken from the face detector's box on each full frame instead of the annotated box.

The detector (:mod:`.detector`) runs once on every frame; its boxes, scores and the 64x64 crops are cached
(:mod:`.cache`) beside the annotated entry, keyed by the source files, the detector's settings and the crop's
scale. A frame where it finds no face takes the ``fallback``, the same two rules as the flown env's
``crop='detector'`` (:mod:`.crops`), made for a data set where each pose is one still frame:

- ``"keep"`` (default): the box of the nearest pose of the same series where a face was found (the pose the
  drone would come from; nearest in degrees of tilt and pan, ties to the pose listed first in ``POSES``),
  cropped from this frame at its place: the person sits in the same chair in every frame of a series, so this
  is the tracker's last box, as the env keeps it. A series with no face found anywhere is blank.
- ``"blank"``: an all-zero crop.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm.auto import tqdm

from .cache import cache_root, load_or_build
from .crops import check_crop
from .detector import BOX_SCALE, Detection, FaceDetector, crop_box
from .grid import OBS_SHAPE, POSES
from .hpid_files import HPIDError, read_box, read_jpeg, resolve_path, scan, source_key

RULES = {"keep": "no face found: the box of the nearest pose of the series where one was found, cropped from this "
                 "frame (blank if the series has none)",
         "blank": "no face found: an all-zero crop"}
_VERSION = 1  # bump when the detected arrays change
_NAMES = ("boxes", "scores", "annotated", "keep_crops", "source_pose")


@dataclass(frozen=True)
class HPIDDetections:
    """The detector on every HPID frame, (n_series, 93, ...) in ``POSES`` order.

    boxes: (x, y, w, h) of the best face in the full frame (pixels), NaN where none was found; scores likewise.
    annotated: the HPID annotation (centre x, centre y, width, height). source_pose: the pose index whose box
    the "keep" crop used (the frame's own where found, -1 where the series has none)."""

    boxes: np.ndarray
    scores: np.ndarray
    annotated: np.ndarray
    keep_crops: np.ndarray
    source_pose: np.ndarray
    detector: str

    @property
    def found(self) -> np.ndarray:
        return ~np.isnan(self.scores)

    def crops(self, fallback: str = "keep") -> np.ndarray:
        """The (n_series, 93, 64, 64, 3) RGB crops with the fallback rule for frames without a face."""
        check_crop("detector", fallback)
        if fallback == "keep":
            return self.keep_crops
        return np.where(self.found[..., None, None, None], self.keep_crops, np.uint8(0))

    def summary(self, series, fallback: str = "keep") -> dict:
        """What the crops of these series are made of: frames, faces found, frames given the fallback."""
        series = list(series)
        found, source = self.found[series], self.source_pose[series]
        blank = int((~found).sum()) if fallback == "blank" else int((source < 0).sum())
        return {"frames": int(found.size), "detected": int(found.sum()),
                "kept": 0 if fallback == "blank" else int((~found & (source >= 0)).sum()), "blank": blank}


def detect_hpid(files: list[list[Path]], source_key: str, cache_dir=None, progress: bool = True,
                scale: float = BOX_SCALE) -> HPIDDetections:
    """The detector on every frame of ``files`` (:func:`mjfrontal.data.hpid_files.scan`), built once into the cache."""
    detector = FaceDetector()
    name = f"{detector!r} scale={scale!r} v{_VERSION}"
    key = hashlib.sha256(f"{source_key} {name}".encode()).hexdigest()[:16]

    def build():
        n = len(files)
        boxes = np.full((n, len(POSES), 4), np.nan)
        scores = np.full((n, len(POSES)), np.nan)
        annotated = np.empty((n, len(POSES), 4), np.int64)
        crops = np.zeros((n, len(POSES), *OBS_SHAPE), np.uint8)
        source = np.full((n, len(POSES)), -1, np.int64)
        jobs = [(s, i, path) for s, paths in enumerate(files) for i, path in enumerate(paths)]
        frames = {}
        for s, i, path in tqdm(jobs, desc="detecting faces in the HPID", unit="img", disable=not progress):
            rgb = cv2.cvtColor(read_jpeg(path), cv2.COLOR_BGR2RGB)
            annotated[s, i] = read_box(path.with_suffix(".txt"))
            det = detector(rgb)
            if det is not None:
                boxes[s, i], scores[s, i] = (det.x, det.y, det.w, det.h), det.score
            frames[i] = rgb
            if i == len(POSES) - 1:  # the series is read: crop each frame from its own or the nearest box
                source[s] = nearest_found(~np.isnan(scores[s]))
                for j, k in enumerate(source[s]):
                    if k >= 0:
                        crops[s, j] = crop_box(frames[j], Detection(*boxes[s, k], scores[s, k]), scale)
                frames = {}
        return ({"boxes": boxes, "scores": scores, "annotated": annotated, "keep_crops": crops,
                 "source_pose": source}, {"detector": name, "n_series": n})

    arrays, meta = load_or_build(cache_root(cache_dir) / f"hpid-detected-{key}", _NAMES, build)
    return HPIDDetections(**arrays, detector=meta["detector"])


def nearest_found(found: np.ndarray) -> np.ndarray:
    """For each of the 93 poses, itself where ``found``, else the nearest pose where it is (degrees of tilt and
    pan; ties to the first in ``POSES``); -1 everywhere when none is."""
    if not found.any():
        return np.full(len(POSES), -1, np.int64)
    poses = np.asarray(POSES, float)
    dist = np.hypot(*(poses[:, None, :] - poses[None, :, :]).transpose(2, 0, 1))
    dist[:, ~found] = np.inf
    return np.argmin(dist, axis=1).astype(np.int64)  # argmin: the first of equal distances; itself at 0


def hpid_detections(path, cache_dir=None, progress: bool = True) -> HPIDDetections:
    """The detector on every frame of the HPID-layout folder ``path`` (the real HPID, or the procedural heads'
    export), from the cache when built before."""
    root = resolve_path(path)
    if root is None:
        raise HPIDError("the detector crops need an HPID-layout folder: pass --hpid PATH or set $MJFRONTAL_HPID")
    files = scan(root)
    return detect_hpid(files, source_key(files), cache_dir, progress)


def report(detections: HPIDDetections, splits: dict, fallback: str) -> dict:
    """The detector crops' part of an evaluation report: the detector, the fallback rule, and per split the
    frames where a face was found, kept from a nearby pose or left blank."""
    return {"detector": detections.detector, "fallback": fallback, "rule": RULES[fallback],
            "frames": {split: detections.summary(series, fallback) for split, series in splits.items()}}
