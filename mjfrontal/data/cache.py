"""An on-disk cache: one folder per key, written atomically, checked on every load, read back memory-mapped.

Each folder's ``meta.json`` records the size and SHA-256 of every other file in it when it is written
(:func:`seal`); :func:`check` compares them before anything is read, so a damaged entry (a flipped byte, a
truncated, emptied, deleted or added file, a garbage ``meta.json``) is refused with the file named, and the
callers (:func:`load_or_build`) build it again and put the new folder in its place (:func:`install`).
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import time
import uuid
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..files import follow_umask

try:
    import fcntl
except ImportError:  # not POSIX: installs are then not serialised (a damaged entry's replacement may race)
    fcntl = None

STALE_AFTER_S = 3600.0
META = "meta.json"
FORMAT = 2  # 2: meta.json records each file's size and sha256


class CacheDamaged(RuntimeError):
    """A cache folder that is not as it was written; the message names the file and what is wrong."""


def cache_root(cache_dir: str | os.PathLike | None = None) -> Path:
    """The cache folder: the argument, else $MJFRONTAL_CACHE, else ~/.cache/mjfrontal."""
    if cache_dir is not None:
        return Path(cache_dir)
    if os.environ.get("MJFRONTAL_CACHE"):
        return Path(os.environ["MJFRONTAL_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "mjfrontal"


def _files(folder: Path) -> list[str]:
    """Every file under ``folder`` but its meta.json, as sorted relative posix paths."""
    names = [(Path(d).relative_to(folder) / n).as_posix() for d, _, files in os.walk(folder) for n in files]
    return sorted(n for n in names if n != META)


def _sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def seal(folder: Path, meta: dict) -> None:
    """Write ``folder/meta.json``: ``meta`` and the size and sha256 of every other file in the folder."""
    files = {name: {"size": (folder / name).stat().st_size, "sha256": _sha256(folder / name)}
             for name in _files(folder)}
    (folder / META).write_text(json.dumps({"format": FORMAT, "meta": meta, "files": files}, indent=1))


def check(folder: Path, expect: tuple[str, ...] = ()) -> dict | None:
    """The metadata of the sound cache folder ``folder``; None when there is no such folder; a
    :class:`CacheDamaged` naming the file when any file differs from what :func:`seal` recorded, or when
    a file named in ``expect`` was never recorded."""
    if not os.path.lexists(folder):
        return None
    meta_path = folder / META
    if not folder.is_dir():
        raise CacheDamaged(f"{folder}: not a cache folder (expected a folder written by mjfrontal)")
    try:
        record = json.loads(meta_path.read_text())
        files, meta = record["files"], record["meta"]
        if record["format"] != FORMAT or not all(set(v) == {"size", "sha256"} for v in files.values()):
            raise ValueError("unexpected fields")
    except FileNotFoundError:
        raise CacheDamaged(f"{meta_path}: missing (the folder holds files but not their record)") from None
    except (ValueError, KeyError, TypeError, AttributeError, UnicodeDecodeError) as e:
        raise CacheDamaged(f"{meta_path}: not a cache record of format {FORMAT} ({e})") from None
    if missing := [name for name in expect if name not in files]:
        raise CacheDamaged(f"{folder / missing[0]}: missing (not recorded in {meta_path})")
    present = _files(folder)
    if extra := sorted(set(present) - set(files)):
        raise CacheDamaged(f"{folder / extra[0]}: not in {meta_path} (a file was added to the entry)")
    for name, want in files.items():
        path = folder / name
        try:
            size = path.stat().st_size
        except FileNotFoundError:
            raise CacheDamaged(f"{path}: missing (recorded in {meta_path})") from None
        if size != want["size"]:
            raise CacheDamaged(f"{path}: {size} bytes, recorded {want['size']} (truncated or overwritten)")
        if _sha256(path) != want["sha256"]:
            raise CacheDamaged(f"{path}: its sha256 differs from the one recorded (the bytes are damaged)")
    return meta


def _sound(folder: Path) -> bool:
    try:
        return check(folder) is not None
    except CacheDamaged:
        return False


@contextlib.contextmanager
def _installing(parent: Path):
    """Writers of one cache folder install one at a time (readers never wait)."""
    if fcntl is None:
        yield
        return
    fd = os.open(parent, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def install(tmp: Path, folder: Path) -> None:
    """Move the complete, sealed folder ``tmp`` to ``folder`` atomically. A sound ``folder`` already there (a
    concurrent writer's) is kept and ``tmp`` removed; a damaged one is replaced.

    A reader sees the old folder, none (for a moment, while a damaged one is swapped out) or the new one.
    Concurrent writers of the same key each build their own ``tmp``; installs are serialised by a lock on
    the parent folder, so a writer never moves a good folder aside.
    """
    aside = None
    with _installing(folder.parent):
        if os.path.lexists(folder):
            if _sound(folder):
                shutil.rmtree(tmp, ignore_errors=True)
                return
            aside = folder.with_name(f"{folder.name}.damaged-{uuid.uuid4().hex[:8]}")
            os.rename(folder, aside)
        os.rename(tmp, folder)
    if aside is not None:
        (shutil.rmtree if aside.is_dir() and not aside.is_symlink() else os.unlink)(aside)


def new_temp(folder: Path) -> Path:
    """An empty sibling folder to build ``folder`` in, never read as an entry."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=folder.name + ".tmp-", dir=folder.parent))


def remove_stale(folder: Path) -> None:
    """Remove the temp folders of ``folder``'s interrupted writes once an hour old (a younger one may be a
    live writer's) and what damaged replacements left behind."""
    for stale in [*folder.parent.glob(folder.name + ".tmp-*"), *folder.parent.glob(folder.name + ".damaged-*")]:
        try:
            if ".damaged-" in stale.name or time.time() - stale.stat().st_mtime > STALE_AFTER_S:
                shutil.rmtree(stale, ignore_errors=True)
        except FileNotFoundError:
            pass


def build_folder(folder: Path, fill: Callable[[Path], dict]) -> None:
    """Build a cache folder: ``fill(tmp)`` writes its files into an empty temp folder and returns the
    metadata; the folder is then sealed and installed. Nothing is left behind if ``fill`` fails."""
    tmp = new_temp(folder)
    try:
        seal(tmp, fill(tmp))
        follow_umask(tmp)  # mkdtemp's 0700, safetensors' 0600: the user's umask instead
        install(tmp, folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    remove_stale(folder)


def ensure(folder: Path, fill: Callable[[Path], dict], expect: tuple[str, ...] = ()) -> dict:
    """The metadata of the sound cache folder ``folder``, built with ``fill`` (see :func:`build_folder`) in
    place of a missing or damaged one. A freshly built folder that fails its check raises
    :class:`CacheDamaged`."""
    try:
        meta = check(folder, expect)
    except CacheDamaged as e:
        warnings.warn(f"rebuilding a damaged cache entry: {e}", RuntimeWarning, stacklevel=3)
        meta = None
    if meta is None:
        build_folder(folder, fill)
        meta = check(folder, expect)
        if meta is None:
            raise CacheDamaged(f"{folder}: gone right after it was written (expected a cache folder)")
    return meta


def _open_arrays(folder: Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    arrays = {}
    for name in names:
        path = folder / f"{name}.npy"
        try:
            arrays[name] = np.load(path, mmap_mode="r", allow_pickle=False)
        except ValueError as e:  # its bytes are as written: a file that was never a plain array
            raise CacheDamaged(f"{path}: not a numpy array file ({e})") from None
    return arrays


def load_entry(folder: Path, names: tuple[str, ...]) -> tuple[dict[str, np.ndarray], dict] | None:
    """The arrays (memory-mapped) and metadata of a sound cache entry; None when there is none; a
    :class:`CacheDamaged` naming the file when it is damaged."""
    meta = check(folder, tuple(f"{n}.npy" for n in names))
    return None if meta is None else (_open_arrays(folder, names), meta)


def _filler(arrays: dict[str, np.ndarray], meta: dict) -> Callable[[Path], dict]:
    def fill(tmp: Path) -> dict:
        for name, array in arrays.items():
            np.save(tmp / f"{name}.npy", np.ascontiguousarray(array), allow_pickle=False)
        return meta

    return fill


def write_entry(folder: Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write the arrays (``name.npy`` each, no pickle) and metadata as the cache entry ``folder``, atomically
    (see :func:`install`); an interrupted write leaves only a temp folder that is never read."""
    build_folder(folder, _filler(arrays, meta))


def load_or_build(folder: Path, names: tuple[str, ...],
                  build: Callable[[], tuple[dict[str, np.ndarray], dict]]) -> tuple[dict[str, np.ndarray], dict]:
    """The entry at ``folder`` as :func:`load_entry` gives it; when it is missing or damaged, ``build()``
    gives (arrays, meta), written in its place."""
    meta = ensure(folder, lambda tmp: _filler(*build())(tmp), tuple(f"{n}.npy" for n in names))
    return _open_arrays(folder, names), meta
