"""Writing a file all at once: a reader sees the old file or the complete new one, never a part; at the user's
umask. And the checks of an output path, done before any work."""
from __future__ import annotations

import contextlib
import os
import stat
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

_UMASK_LOCK = threading.Lock()


def umask() -> int:
    """The process's umask, read without changing it where Linux says it (/proc/self/status), else set and
    restored at once."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def follow_umask(path: str | os.PathLike) -> None:
    """Give ``path`` the mode a plain ``open`` or ``mkdir`` would have (0644 and 0755 at umask 022), and, for a
    folder, everything inside it: writers such as safetensors (0600) and ``tempfile.mkdtemp`` (0700) make
    theirs private. Symbolic links are left alone."""
    mask = umask()
    path = Path(path)
    paths = [path]
    if path.is_dir() and not path.is_symlink():
        for root, dirs, files in os.walk(path):
            paths += [Path(root) / name for name in (*dirs, *files)]
    for p in paths:
        mode = os.lstat(p).st_mode
        if stat.S_ISLNK(mode):
            continue
        os.chmod(p, (0o777 if stat.S_ISDIR(mode) else 0o666) & ~mask)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (``.<name>.tmp<suffix>``) for the caller to write; when the block
    ends without an error it is flushed to disk, given the umask's mode and renamed onto ``path``, else
    removed, ``path`` untouched.

    ``suffix``: for writers that choose the format by the name's extension (imageio's FFMPEG)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{suffix}")
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        follow_umask(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _writable_parent(path: Path, flag: str) -> None:
    for parent in path.absolute().parents:  # the nearest one that exists must be a folder we may write in
        if parent.exists():
            if not parent.is_dir():
                raise ValueError(f"argument {flag}: cannot write {path}: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ValueError(f"argument {flag}: cannot write {path}: no permission to write in {parent}")
            return
        if parent.is_symlink():
            raise ValueError(f"argument {flag}: cannot write {path}: {parent} is a broken symbolic link")


def check_output(path: str | os.PathLike, flag: str, suffixes: Iterable[str] | None = None) -> Path:
    """``path`` as a Path if a file can be written there, checked before any work: with ``suffixes`` (".mp4")
    its extension must be one of them (case aside); it must not be a folder, and the nearest of its parents
    that exists must be a writable folder. Else ValueError naming ``flag`` and the path."""
    path = Path(path)
    if suffixes is not None:
        suffixes = sorted(suffixes)
        if path.suffix.lower() not in suffixes:
            got = f"extension {path.suffix!r}" if path.suffix else "no extension"
            raise ValueError(f"argument {flag}: {path} has {got}; supported: {', '.join(suffixes)}")
    if path.is_dir():
        raise ValueError(f"argument {flag}: {path} is a folder; expected a file path")
    _writable_parent(path, flag)
    return path


def check_output_dir(path: str | os.PathLike, flag: str) -> Path:
    """``path`` as a Path if it is a folder, or one can be made there (see :func:`check_output`)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"argument {flag}: {path} is a file; expected a folder")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise ValueError(f"argument {flag}: no permission to write in {path}")
        return path
    _writable_parent(path, flag)
    return path
