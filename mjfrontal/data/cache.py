"""An on-disk cache of decoded arrays: one folder per key, written atomically, read back memory-mapped."""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

STALE_AFTER_S = 3600.0


def cache_root(cache_dir: str | os.PathLike | None = None) -> Path:
    """The cache folder: the argument, else $MJFRONTAL_CACHE, else ~/.cache/mjfrontal."""
    if cache_dir is not None:
        return Path(cache_dir)
    if os.environ.get("MJFRONTAL_CACHE"):
        return Path(os.environ["MJFRONTAL_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "mjfrontal"


def load_entry(folder: Path, names: tuple[str, ...]) -> tuple[dict[str, np.ndarray], dict] | None:
    """The arrays and metadata of a complete cache entry, or None when there is none."""
    meta_path = folder / "meta.json"
    if not meta_path.is_file():
        return None
    arrays = {n: np.load(folder / f"{n}.npy", mmap_mode="r", allow_pickle=False) for n in names}
    return arrays, json.loads(meta_path.read_text())


def write_entry(folder: Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Write the entry into a temporary sibling folder, then rename it into place.

    A reader sees either no entry or a complete one; concurrent writers of the same key (parallel training
    trials) each write their own temp folder and the first rename wins. An interrupted write leaves only a
    temp folder that is never read, removed by a later successful write once it is an hour old (a younger
    one may be a live writer's).
    """
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=folder.name + ".tmp-", dir=folder.parent))
    try:
        for name, array in arrays.items():
            np.save(tmp / f"{name}.npy", np.ascontiguousarray(array), allow_pickle=False)
        (tmp / "meta.json").write_text(json.dumps(meta, indent=1))
        try:
            os.rename(tmp, folder)
        except OSError:
            if not (folder / "meta.json").is_file():  # a concurrent writer did not finish it either
                raise
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for stale in folder.parent.glob(folder.name + ".tmp-*"):
        try:
            if time.time() - stale.stat().st_mtime > STALE_AFTER_S:
                shutil.rmtree(stale, ignore_errors=True)
        except FileNotFoundError:
            pass
