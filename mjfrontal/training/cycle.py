"""The evaluation at each checkpoint of a training run, shared by the DQN and PPO trainers: the paper's protocol
run on the checkpoint's network with the training's RNG streams left as they were, its row in the run's table,
and ``best.safetensors``, a copy of the weights of the checkpoint with the highest mean reward on the split
``select`` names (train, as the paper chose, unless the run says otherwise)."""
from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..evaluation.protocol import evaluate
from ..files import atomic_write
from .logs import CsvTable, Scalars

# a table's column f"{split}_{metric}" holds this attribute of the split's SplitResult
METRICS = {"reward": "mean_reward", "tilt": "mean_abs_tilt", "pan": "mean_abs_pan",
           "sign_changes": "sign_changes", "reversals": "reversals"}


class Evaluations:
    """A run's evaluations: ``table`` (one row per checkpoint), the weights of each under ``out/weights/``,
    ``out/best.safetensors``. ``protocol``: the keyword arguments of every :func:`evaluate` call; ``line``:
    how a row is printed (through tqdm while a progress bar runs); ``select``: the split whose reward picks
    the best checkpoint, or None for evaluations that only inform (they copy nothing)."""

    def __init__(self, out: Path, table: CsvTable, line: Callable[[dict], str], progress: bool,
                 scalars: Scalars | None = None, select: str | None = "train", **protocol):
        self.out, self.table, self.line, self.progress, self.scalars = out, table, line, progress, scalars
        self.select, self.protocol = select, protocol

    def weights_path(self, step: int) -> Path:
        return self.out / "weights" / f"step_{step:07d}.safetensors"

    def say(self, text: str) -> None:
        if self.progress:
            tqdm.write(text)
        else:
            print(text, flush=True)

    def run(self, step: int, agent) -> dict:
        """Evaluate ``agent``, the network whose weights are at ``weights_path(step)``; append and print its row
        and update the best copy."""
        np_state = np.random.get_state()  # the evaluation must not move the training's RNG streams
        with torch.random.fork_rng(devices=[]):
            results = evaluate(agent, progress=False, **self.protocol)
        np.random.set_state(np_state)
        row = {"step": step}
        for r in results:
            prefix = f"{r.split}_"
            row |= {f: getattr(r, METRICS[f[len(prefix):]]) for f in self.table.fields if f.startswith(prefix)}
        self.table.append(row)
        if self.scalars is not None:
            self.scalars.add(row, step)
        self.say(self.line(row))
        self.copy_best()
        return row

    def best_row(self) -> dict | None:
        """The trained checkpoint (step > 0) with the highest reward on the ``select`` split as the table holds
        it, the first of ties: read back from the table, a resumed run picks as the uninterrupted one did."""
        trained = [r for r in self.table.rows() if r["step"] > 0]
        if not trained or self.select is None:
            return None
        return max(trained, key=lambda r: r[f"{self.select}_reward"])

    def copy_best(self) -> None:
        best = self.best_row()
        if best is not None:
            self.keep_as_best(self.weights_path(int(best["step"])))

    def keep_as_best(self, weights: Path) -> None:
        """Copy ``weights`` to ``out/best.safetensors``, atomically."""
        with atomic_write(self.out / "best.safetensors") as tmp:
            shutil.copyfile(weights, tmp)
