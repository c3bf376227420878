"""The sim-to-real DQN's first stage: a pose regressor fit on the same procedural set, whose convolutions the
DQN then starts from and keeps fixed (``DQNConfig.init_from`` and ``freeze``).

A regressor's features are made to read the pose and nothing else of the face, which is what carries from the
procedural heads to real ones (its controller flies real faces better than a DQN trained from scratch on the
same images); the DQN learns its dense layers on top.

The fit checkpoints after each epoch into a folder beside its output (``trunk/epoch_XXX/`` beside
``trunk.safetensors``):
  tensors.safetensors   the network (batch norm statistics included), AdamW's state, the augmentation's
                        generator and torch's global RNG state
  state.json            the epoch, the optimizer's parameter groups, the schedule, the data set's fingerprint
                        and the config
  meta.json             each file's size and SHA-256 (``data.cache.seal``)
written into a temporary folder and renamed into place; the newest two are kept, and the folder is removed
once ``trunk.safetensors`` is written."""
from __future__ import annotations

import json
import os
import shutil
import warnings
from dataclasses import asdict
from pathlib import Path

from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from tqdm.auto import tqdm

from ..agents.init_from import trunk_tensors
from ..agents.pose import PoseConfig, PoseFit, save_pose_net
from ..agents.weights import read_metadata
from ..data.cache import CacheDamaged, check
from .checkpoint import commit_folder, differences, new_folder
from .config import torch_threads

EPOCH_PREFIX = "epoch_"
EPOCH_FILES = ("tensors.safetensors", "state.json")
KEEP_EPOCHS = 2


def checkpoint_folder(path: str | os.PathLike) -> Path:
    """Where the fit of ``path`` (``OUT/trunk.safetensors``) checkpoints its epochs: ``OUT/trunk/``."""
    path = Path(path)
    return path.with_name(path.stem)


def list_epochs(folder: Path) -> list[Path]:
    """The epoch checkpoints in ``folder`` under their final names, oldest first."""
    if not folder.is_dir():
        return []
    found = [p for p in folder.iterdir() if p.is_dir() and p.name.startswith(EPOCH_PREFIX)
             and p.name[len(EPOCH_PREFIX):].isdigit()]
    return sorted(found, key=lambda p: int(p.name[len(EPOCH_PREFIX):]))


def pose_trunk(faces, path: str | os.PathLike, config: PoseConfig, progress: bool = True,
               resume: bool = True, threads: int = 1) -> Path:
    """The pose regressor of ``faces``' train split at ``path``: trained and written (atomically) if the file
    is not there yet, else the one there. A file found there is reused only if its metadata names this data
    set and this config (the seed included), and is checked readable and finite; anything else is refused,
    naming what differs.

    The fit checkpoints every epoch (:func:`checkpoint_folder`); with ``resume`` a fit that was stopped goes
    on from its newest intact checkpoint and ends with the same tensors, bit for bit, as one never stopped (a
    damaged checkpoint is named in a warning and the one before it used). Checkpoints of another data set or
    config are refused, naming what differs. Without ``resume`` they are removed and the fit starts again.

    ``threads``: the fit's torch threads (the main job passes the DQN's ``torch_threads``), set for the fit
    and restored after: the trunk depends on it, never on the process's default or the machine's cores."""
    path = Path(path)
    folder = checkpoint_folder(path)
    expected = {"data": faces.source, "config": json.dumps(asdict(config))}
    if path.exists():
        found = read_metadata(path)
        for key, value in expected.items():
            if found.get(key) != value:
                raise ValueError(f"{path} was fit with another {key} than this run's: it holds {key}="
                                 f"{found.get(key)!r}, this run needs {value!r}; delete it to fit the trunk again, "
                                 "or use another --out")
        trunk_tensors(path)
        shutil.rmtree(folder, ignore_errors=True)  # left by a kill after the file was written
        return path
    record = {"data": faces.fingerprint(), "config": asdict(config)}
    with torch_threads(threads):
        fit = PoseFit(faces, faces.splits()["train"], config)
        if resume:
            _resume(fit, folder, record)
        else:
            shutil.rmtree(folder, ignore_errors=True)
        for _ in tqdm(range(fit.epoch, config.epochs), desc="pose regressor", unit="epoch", disable=not progress,
                      initial=fit.epoch, total=config.epochs):
            fit.run_epoch()
            _save_epoch(fit, folder, record)
    written = save_pose_net(fit.finish(), path, **expected)
    shutil.rmtree(folder, ignore_errors=True)
    return written


def _save_epoch(fit: PoseFit, folder: Path, record: dict) -> None:
    final = folder / f"{EPOCH_PREFIX}{fit.epoch:03d}"
    tmp = new_folder(final)
    save_file(fit.tensors(), str(tmp / "tensors.safetensors"))
    (tmp / "state.json").write_text(json.dumps(fit.state() | record, indent=1))
    commit_folder(tmp, final, {"pose_trunk_epoch": fit.epoch})
    for old in list_epochs(folder)[:-KEEP_EPOCHS]:
        shutil.rmtree(old, ignore_errors=True)


def _resume(fit: PoseFit, folder: Path, record: dict) -> None:
    """Restore ``fit`` from the newest intact epoch checkpoint in ``folder``, if any."""
    for stale in folder.glob(".tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)  # a killed writer's
    for epoch in reversed(list_epochs(folder)):
        try:
            check(epoch, expect=EPOCH_FILES)
            state = json.loads((epoch / "state.json").read_text())
            tensors = load_file(str(epoch / "tensors.safetensors"))
        except (CacheDamaged, ValueError, OSError, SafetensorError) as exc:
            warnings.warn(f"skipping a damaged pose trunk checkpoint: {exc}", RuntimeWarning, stacklevel=3)
            continue
        if changed := differences({k: state.get(k) for k in record}, record):
            raise ValueError(f"{epoch} was fit on another data set or config than this run's ({'; '.join(changed)});"
                             f" delete {folder} to fit the trunk again, or use another --out")
        try:
            fit.restore(tensors, state)
        except (KeyError, ValueError, TypeError, RuntimeError) as exc:
            raise ValueError(f"{epoch}: does not fit this pose regressor ({exc}); delete {folder} to fit the "
                             "trunk again") from exc
        if not 0 < fit.epoch <= fit.cfg.epochs:
            raise ValueError(f"{epoch / 'state.json'}: epoch {fit.epoch}, expected 1 to {fit.cfg.epochs}")
        return
