"""Writing procedural heads as an HPID-layout folder, so ``load_hpid`` (and everything above it) reads them.

Person p (1-based) of ``export_hpid(out, persons, seed)`` is ``subject(seed * 1000 + p)``; its series 1 and 2
are ``series_variant(head, 1)`` and ``series_variant(head, 2)``. The export is atomic: it is written into a
hidden sibling folder that is renamed to ``out`` only once complete, and removed if anything fails.
"""
from __future__ import annotations

import multiprocessing
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import cv2
from tqdm.auto import tqdm

from ...files import follow_umask
from ..grid import POSES, SERIES_PER_PERSON
from .capture import DEFAULT_CAPTURE, Capture
from .head import series_variant, subject

JPEG_QUALITY = 90
MAX_PERSONS = 99  # the file names hold the person as two digits


def person_subject(person: int, seed: int = 0) -> int:
    """The subject id of person ``person`` (1-based) in the export with ``seed``."""
    return seed * 1000 + person


def export_hpid(out: str | os.PathLike, persons: int = 15, seed: int = 0, progress: bool = True, *,
                workers: int | None = None, capture: Capture = DEFAULT_CAPTURE,
                callback: Callable[[int, int], None] | None = None) -> Path:
    """Render ``persons`` procedural heads x 2 series x 93 poses into the HPID layout at ``out``.

    ``out`` must not exist or be an empty folder; its parent is created if missing. ``workers`` processes
    render in parallel (default: one per CPU, at most one per series). ``callback(person, series)`` is called
    after each series is written; an exception from it aborts the export. ``capture`` is how the studio
    photographs each label (``capture.Capture``; a randomised one draws series (p, s)'s session from
    ``(seed, p, s)``). Returns ``out`` as a Path.

    Workers are spawned processes, so a script that calls this with workers > 1 needs the usual
    ``if __name__ == "__main__":`` guard.
    """
    out = _check(out, persons, seed, workers)
    jobs = [(p, s) for p in range(1, persons + 1) for s in range(1, SERIES_PER_PERSON + 1)]
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    workers = max(1, min(workers, len(jobs)))
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    except OSError as err:
        raise ValueError(f"out: cannot write in the parent folder {out.parent} ({err.strerror}); expected a "
                         f"writable folder") from None
    bar = tqdm(total=len(jobs) * len(POSES), unit="img", desc="rendering synthetic HPID", disable=not progress)
    try:
        for p in range(1, persons + 1):
            (tmp / f"Person{p:02d}").mkdir()
        args = [(tmp, p, s, seed, capture) for p, s in jobs]
        if workers == 1:
            _collect(map(_render_series, args), bar, callback)
        else:
            # spawned, not forked: each worker starts its own GL; terminated at once on any failure
            pool = multiprocessing.get_context("spawn").Pool(workers)
            try:
                _collect(pool.imap_unordered(_render_series, args), bar, callback)
                pool.close()
            except BaseException:
                pool.terminate()
                raise
            finally:
                pool.join()
        if out.exists():
            out.rmdir()  # checked empty above
        follow_umask(tmp)  # not mkdtemp's 0700
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        bar.close()
    return out


def _collect(done, bar, callback) -> None:
    for person, series in done:
        bar.update(len(POSES))
        if callback is not None:
            callback(person, series)


def _render_series(job: tuple[Path, int, int, int, Capture]) -> tuple[int, int]:
    from .studio import Studio  # imported here so that workers set up their own GL

    root, person, series, seed, capture = job
    head = capture.head(series_variant(subject(person_subject(person, seed)), series))
    folder = root / f"Person{person:02d}"
    with Studio(head, capture=capture, session_seed=[seed, person, series]) as studio:
        for index, (tilt, pan) in enumerate(POSES):
            frame, (x, y, w, h) = studio.render(tilt, pan)
            name = f"person{person:02d}{series}{index:02d}{tilt:+d}{pan:+d}"
            path = folder / f"{name}.jpg"
            if not cv2.imwrite(str(path), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR),
                               [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]):
                raise OSError(f"could not write {path}")
            (folder / f"{name}.txt").write_text(f"{name}.jpg\n\nFace\n{x}\n{y}\n{w}\n{h}\n")
    return person, series


def _check(out, persons, seed, workers) -> Path:
    if isinstance(persons, bool) or not isinstance(persons, int) or not 1 <= persons <= MAX_PERSONS:
        raise ValueError(f"persons must be an int in 1..{MAX_PERSONS}, got {persons!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be None or an int >= 1, got {workers!r}")
    try:
        out = Path(out).expanduser().absolute()
    except TypeError:
        raise ValueError(f"out must be a path, got {out!r}") from None
    if out.exists():
        if not out.is_dir():
            raise ValueError(f"out: {out} exists and is not a folder (expected a new or empty folder)")
        if any(out.iterdir()):
            raise ValueError(f"out: {out} exists and is not empty (expected a new or empty folder)")
    parent = out.parent
    if parent.exists() and not parent.is_dir():
        raise ValueError(f"out: its parent {parent} is not a folder (expected a writable folder)")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"out: cannot create the parent folder {parent} ({err.strerror}); expected a "
                         f"writable folder") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"out: the parent folder {parent} is not writable (expected a writable folder)")
    return out
