"""The Head Pose Image Database's files: its folder layout, its annotation files, its JPEGs and the authors' crop
(:mod:`.hpid` decodes them into a FaceSet; :mod:`.detected` runs the face detector on the same frames).

Layout: ``PersonNN/personNNSII<tilt><pan>.jpg`` (NN person, S series 1 or 2, II pose index, signed tilt and
pan) each with a ``.txt`` beside it: the file name, a blank line, ``Face``, then the face box centre x, centre
y, width and height. The crop is the authors' own: the box with half sizes ``w//2``, ``h//2``, clamped to the
image, resized to 64x64 with OpenCV's bilinear ``cv2.resize``.
"""
from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import cv2
import numpy as np
import simplejpeg

from .grid import OBS_SIZE, POSE_INDEX, POSES, SERIES_PER_PERSON, series_id

ENV_VAR = "MJFRONTAL_HPID"
VIEW_SIZE = 256
FORMAT_VERSION = 1  # bump when the decoded arrays change
_FILE_RE = re.compile(r"^person(\d{2})([12])(\d{2})([+-]\d+)([+-]\d+)\.jpg$")
_PERSON_RE = re.compile(r"^Person(\d{2})$")


class HPIDError(ValueError):
    """A dataset folder that is not the HPID layout; the message names the file and what was expected."""


def resolve_path(path: str | os.PathLike | None = None) -> Path | None:
    """The HPID folder: the argument, else $MJFRONTAL_HPID, else None."""
    if path is None:
        path = os.environ.get(ENV_VAR) or None
    return None if path is None else Path(path).expanduser()


def scan(root: Path) -> list[list[Path]]:
    """The image paths per series index (each in ``POSES`` order), after checking the layout is complete."""
    if not root.is_dir():
        raise HPIDError(f"HPID folder not found: {root} (expected a folder holding Person01, Person02, ...)")
    persons = sorted(int(m.group(1)) for d in root.iterdir() if d.is_dir() and (m := _PERSON_RE.match(d.name)))
    if not persons:
        raise HPIDError(f"{root}: no PersonNN folders found (expected Person01, Person02, ...)")
    expected = list(range(1, persons[-1] + 1))
    if persons != expected:
        missing = sorted(set(expected) - set(persons))
        raise HPIDError(f"{root}: missing folder(s) " + ", ".join(f"Person{p:02d}" for p in missing)
                        + f" (persons must run 01..{persons[-1]:02d} without gaps)")
    series: list[list[Path | None]] = [[None] * len(POSES) for _ in range(SERIES_PER_PERSON * len(persons))]
    for person in persons:
        folder = root / f"Person{person:02d}"
        for path in sorted(folder.glob("*.jpg")):
            m = _FILE_RE.match(path.name)
            if m is None or int(m.group(1)) != person:
                raise HPIDError(f"{path}: unexpected file name (expected person{person:02d}SII<tilt><pan>.jpg, "
                                f"e.g. person{person:02d}146+0+0.jpg)")
            pose = (int(m.group(4)), int(m.group(5)))
            if pose not in POSE_INDEX:
                raise HPIDError(f"{path}: unexpected pose tilt={pose[0]:+d}, pan={pose[1]:+d} (expected tilt in "
                                "{-90,-60,-30,-15,0,15,30,60,90} and pan in {-90,-75,...,90}; pan 0 at tilt ±90)")
            slot = series[series_id(person, int(m.group(2)))]
            if slot[POSE_INDEX[pose]] is not None:
                raise HPIDError(f"{path}: pose tilt={pose[0]:+d}, pan={pose[1]:+d} appears twice in its series "
                                f"(also {slot[POSE_INDEX[pose]].name})")
            slot[POSE_INDEX[pose]] = path
        for s in range(SERIES_PER_PERSON):
            slot = series[series_id(person, s + 1)]
            missing = [POSES[i] for i, p in enumerate(slot) if p is None]
            if missing:
                t, p = missing[0]
                raise HPIDError(f"{folder}: series {s + 1} is missing {len(missing)} of its 93 poses, e.g. "
                                f"person{person:02d}{s + 1}{POSE_INDEX[(t, p)]:02d}{t:+d}{p:+d}.jpg")
    return series  # type: ignore[return-value]


def read_box(txt: Path) -> tuple[int, int, int, int]:
    """The face box (centre x, centre y, width, height) of an HPID annotation file."""
    if not txt.is_file():
        raise HPIDError(f"{txt}: annotation file missing (expected the face box beside {txt.stem}.jpg)")
    lines = [line.strip() for line in txt.read_text(errors="replace").splitlines()]
    if len(lines) < 7 or lines[2] != "Face":
        raise HPIDError(f"{txt}: malformed annotation (expected 7 lines: file name, blank, 'Face', "
                        f"centre x, centre y, width, height)")
    try:
        x, y, w, h = (int(v) for v in lines[3:7])
    except ValueError:
        raise HPIDError(f"{txt}: malformed annotation: lines 4-7 must be integers, got {lines[3:7]}") from None
    if w <= 0 or h <= 0:
        raise HPIDError(f"{txt}: face box width and height must be positive, got {w}x{h}")
    return x, y, w, h


def crop_face(image_bgr: np.ndarray, box: tuple[int, int, int, int], where: Path | str = "image") -> np.ndarray:
    """The authors' crop: rows max(y-h//2,0):min(y+h//2,H), columns likewise, bilinear to 64x64 (BGR in, BGR out)."""
    x, y, w, h = box
    height, width = image_bgr.shape[:2]
    if not (0 <= x < width and 0 <= y < height):
        raise HPIDError(f"{where}: face box centre ({x}, {y}) lies outside the {width}x{height} image")
    rows = slice(max(y - h // 2, 0), min(y + h // 2, height))
    cols = slice(max(x - w // 2, 0), min(x + w // 2, width))
    patch = image_bgr[rows, cols]
    if patch.shape[0] == 0 or patch.shape[1] == 0:
        raise HPIDError(f"{where}: face box {box} is empty once clamped to the {width}x{height} image")
    return cv2.resize(patch, (OBS_SIZE, OBS_SIZE))


def read_jpeg(path: Path) -> np.ndarray:
    """The BGR image of a sound JPEG file, decoded by OpenCV. OpenCV decodes a damaged JPEG without an error
    (libjpeg only prints "Corrupt JPEG data: premature end of data segment" and the rows it lacks come out
    grey), so the file is first decoded strictly by libjpeg-turbo (simplejpeg, ``strict=True``: a libjpeg
    warning is an error), naming the file: a file cut short, corrupt data (even one that still ends in FF D9),
    and bytes after the end-of-image marker FF D9 (NUL padding is allowed) each get their own message."""
    data = path.read_bytes()
    if data[:2] != b"\xff\xd8":
        raise HPIDError(f"{path}: not a decodable JPEG image (it does not start with the JPEG marker FF D8)")
    body = data.rstrip(b"\0")
    try:
        simplejpeg.decode_jpeg(data, colorspace="BGR", strict=True)
    except ValueError as exc:
        if body[-2:] != b"\xff\xd9":
            raise HPIDError(f"{path}: truncated JPEG ({len(data)} bytes, no end-of-image marker FF D9 at the end; "
                            f"libjpeg: {exc})") from None
        raise HPIDError(f"{path}: corrupt JPEG data (libjpeg: {exc}); decoded anyway it would show grey or "
                        "garbled rows") from None
    if body[-2:] != b"\xff\xd9":
        extra = len(body) - (body.rfind(b"\xff\xd9") + 2)
        raise HPIDError(f"{path}: {extra} byte(s) after the end-of-image marker FF D9 (the image itself is "
                        "complete); a JPEG ends at FF D9 (NUL padding after it is allowed)")
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise HPIDError(f"{path}: not a decodable JPEG image")
    return image


def source_key(files: list[list[Path]]) -> str:
    """A hash of every source file's name and bytes (images and annotations) and of the decoder version."""
    digest = hashlib.sha256(f"hpid-v{FORMAT_VERSION}-{OBS_SIZE}-{VIEW_SIZE}".encode())
    for paths in files:
        for path in paths:
            for f in (path, path.with_suffix(".txt")):
                digest.update(f.name.encode())
                try:
                    digest.update(f.read_bytes())
                except FileNotFoundError:
                    digest.update(b"<missing>")  # reported with its name by _decode
    return digest.hexdigest()[:16]
