"""A face detector for the drone's whole camera frame: dlib's built-in HOG frontal face detector.

``dlib.get_frontal_face_detector()`` ships inside the dlib wheel (the ``dlib-bin`` package: prebuilt wheels of
dlib, Boost licence): no model file, no download, CPU only, deterministic. It is a linear SVM on HOG features
over an image pyramid (5 filters: front, left, right, front turned left, front turned right), scanning an 80x80
window, so a face smaller than about 80 px is missed unless the frame is upsampled (``upsample``: each
upsampling doubles the frame's size and costs about 4x the time).

Chosen against the other candidates (docs/detector.md has the measured table): mediapipe's BlazeFace finds
more faces, faster, but the official mediapipe wheels no longer carry its model and the one that does (an
unofficial rebuild) would replace the project's OpenCV and pull jax and protobuf<5; no wheel packages YuNet's
ONNX file for ``cv2.FaceDetectorYN`` (the YuNet wrappers download it at run time). dlib's HOG detector misses
profiles, as a real drone's detector does: that is what issue 16 measures.

``adjust_threshold`` is dlib's own threshold offset on the SVM score (negative: more detections). The default,
-0.5, finds more of the HPID's faces than dlib's 0 with almost no box off the face (docs/detector.md); the
HPID's plain backgrounds leave little to mistake for a face.

The crop (:func:`crop_box`) is the authors' HPID crop (:func:`mjfrontal.data.hpid_files.crop_face`: the box's
half sizes clamped to the frame, bilinear to 64x64) of the detector's box scaled by ``BOX_SCALE`` about its
centre: dlib's box is larger than the HPID's tight annotation (median side ratio 1.30 on the train persons'
frames), and the scale makes a detector crop frame the face as the annotated crops the agents learnt on do.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .hpid_files import crop_face

ADJUST_THRESHOLD = -0.5
UPSAMPLE = 0
# The HPID annotation's size over the detector's (sqrt of the area ratio), median over the detections on the
# train persons' (01-10) frames of both series: docs/make_detector_figures.py prints it.
BOX_SCALE = 0.77


@dataclass(frozen=True)
class Detection:
    """A face box in pixels of the frame it was found in: ``x``, ``y`` its top-left corner, ``w``, ``h`` its
    width and height (it may reach past the frame's edges); ``score`` the detector's SVM score (higher: more
    confident; at least ``adjust_threshold``)."""

    x: float
    y: float
    w: float
    h: float
    score: float

    @property
    def centre(self) -> tuple[float, float]:
        return self.x + self.w / 2, self.y + self.h / 2


class FaceDetector:
    """dlib's HOG frontal face detector; calling it on a uint8 (H, W, 3) RGB frame gives the best-scoring face
    or None. Deterministic: the same frame gives the same box."""

    def __init__(self, upsample: int = UPSAMPLE, adjust_threshold: float = ADJUST_THRESHOLD):
        import dlib

        if isinstance(upsample, bool) or not isinstance(upsample, int) or upsample < 0:
            raise ValueError(f"upsample must be an integer >= 0 (times the frame is doubled), got {upsample!r}")
        if not np.isfinite(adjust_threshold):
            raise ValueError(f"adjust_threshold must be a finite number, got {adjust_threshold!r}")
        self.upsample, self.adjust_threshold = upsample, float(adjust_threshold)
        self._detector = dlib.get_frontal_face_detector()

    def __repr__(self) -> str:
        return f"FaceDetector(dlib HOG, upsample={self.upsample}, adjust_threshold={self.adjust_threshold:g})"

    def __call__(self, rgb: np.ndarray) -> Detection | None:
        if not (isinstance(rgb, np.ndarray) and rgb.dtype == np.uint8 and rgb.ndim == 3 and rgb.shape[2] == 3):
            got = f"{rgb.dtype} array of shape {rgb.shape}" if isinstance(rgb, np.ndarray) else type(rgb).__name__
            raise ValueError(f"the face detector takes a uint8 (H, W, 3) RGB frame, got a {got}")
        rects, scores, _ = self._detector.run(np.ascontiguousarray(rgb), self.upsample, self.adjust_threshold)
        if not len(rects):
            return None
        best = int(np.argmax(scores))  # the first of equal scores
        r = rects[best]
        return Detection(float(r.left()), float(r.top()), float(r.width()), float(r.height()), float(scores[best]))


def crop_box(rgb: np.ndarray, box: Detection, scale: float = BOX_SCALE) -> np.ndarray:
    """The paper's 64x64 crop of ``box`` in the frame ``rgb`` (the HPID crop, :func:`crop_face`), the box's
    sides scaled by ``scale`` about its centre; channels come out in the order they go in."""
    return crop_face(rgb, hpid_box(box, scale, rgb.shape), where="the detector's frame")


def hpid_box(box: Detection, scale: float = BOX_SCALE,
             shape: tuple[int, ...] | None = None) -> tuple[int, int, int, int]:
    """``box`` as the HPID annotation writes one: integer centre x, centre y, width, height, the sides scaled
    by ``scale``; with the frame's ``shape``, the centre is kept inside the frame."""
    cx, cy = box.centre
    x, y = int(np.floor(cx)), int(np.floor(cy))
    if shape is not None:
        x, y = min(max(x, 0), shape[1] - 1), min(max(y, 0), shape[0] - 1)
    return x, y, max(int(round(box.w * scale)), 2), max(int(round(box.h * scale)), 2)
