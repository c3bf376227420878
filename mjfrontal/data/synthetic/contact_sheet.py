"""A contact sheet of procedural heads: per subject a frontal frame with its face box and the face crops
(what the agent sees) at a few HPID poses. docs/contact_sheet.png is ``contact_sheet("docs/contact_sheet.png")``."""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ..hpid_files import crop_face
from .export import person_subject
from .head import series_variant, subject
from .studio import Studio

POSES = ((0, -90), (0, -45), (0, 0), (0, 45), (0, 90), (-60, 0), (60, 0))


def contact_sheet(path: str | os.PathLike, subjects: int = 16, seed: int = 0,
                  poses: tuple[tuple[int, int], ...] = POSES, cell: int = 96, blocks: int = 2) -> Path:
    """Write a PNG of persons 1..``subjects`` of ``export_hpid(seed=seed)`` (series 1), ``blocks`` side by side."""
    if subjects < 1:
        raise ValueError(f"subjects must be >= 1, got {subjects}")
    rows = [_row(series_variant(subject(person_subject(p, seed)), 1), p, poses, cell) for p in range(1, subjects + 1)]
    per_block = -(-len(rows) // blocks)
    rows += [np.full_like(rows[0], 255)] * (per_block * blocks - len(rows))
    header = _header(poses, cell, rows[0].shape[1])
    cols = [np.vstack([header] + rows[b * per_block:(b + 1) * per_block]) for b in range(blocks)]
    gap = np.full((cols[0].shape[0], 12, 3), 255, np.uint8)
    sheet = np.hstack([c if i == 0 else np.hstack([gap, c]) for i, c in enumerate(cols)])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), sheet, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise OSError(f"could not write {path}")
    return path


def _row(params, person: int, poses, cell: int) -> np.ndarray:
    with Studio(params) as studio:
        frame, (x, y, w, h) = studio.render(0, 0)
        frame = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
        thumb = frame.copy()
        cv2.rectangle(thumb, (x - w // 2, y - h // 2), (x + w // 2, y + h // 2), (0, 200, 0), 2)
        thumb = cv2.resize(thumb, (cell * 4 // 3, cell), interpolation=cv2.INTER_AREA)
        cv2.putText(thumb, f"{person:02d}", (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        crops = []
        for tilt, pan in poses:
            img, box = studio.render(tilt, pan)
            crop = crop_face(cv2.cvtColor(img, cv2.COLOR_RGB2BGR), box)  # the agent's 64x64 input
            crops.append(cv2.resize(crop, (cell, cell), interpolation=cv2.INTER_NEAREST))
    return np.hstack([thumb] + crops)


def _header(poses, cell: int, width: int) -> np.ndarray:
    header = np.full((22, width, 3), 255, np.uint8)
    cv2.putText(header, "frame", (4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for i, (tilt, pan) in enumerate(poses):
        cv2.putText(header, f"{tilt:+d},{pan:+d}", (cell * 4 // 3 + i * cell + 6, 15), cv2.FONT_HERSHEY_SIMPLEX,
                    0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return header

