"""The run's tables: log.csv (one row per episode), table3.csv (one row per evaluation), TensorBoard scalars."""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from ..files import atomic_write

LOG_FIELDS = ("step", "episode", "episode_reward", "epsilon", "mean_q", "loss", "steps_per_s")
TABLE3_FIELDS = ("step", "train_reward", "train_tilt", "train_pan", "test_reward", "test_tilt", "test_pan")
# the real HPID scored beside a sim-to-real run: the development persons 1-10 only (the exam stays closed)
REAL_FIELDS = TABLE3_FIELDS[:4]


class CsvTable:
    """An append-only CSV with a fixed header; ``truncate(step)`` drops the rows after ``step`` (on resume)."""

    def __init__(self, path: Path, fields: tuple[str, ...]):
        self.path, self.fields = path, fields
        if not path.exists() or path.stat().st_size == 0:
            with open(path, "w", newline="") as f:
                csv.writer(f).writerow(fields)

    def rows(self) -> list[dict]:
        with open(self.path, newline="") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != self.fields:
                raise ValueError(f"{self.path}: header {reader.fieldnames}, expected {list(self.fields)}")
            # a row cut short by a kill is dropped
            return [{k: float(v) for k, v in row.items()} for row in reader if None not in row.values()
                    and "" not in row.values()]

    def append(self, row: dict) -> None:
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerow([_fmt(row[k]) for k in self.fields])

    def truncate(self, step: int) -> list[dict]:
        kept = [r for r in self.rows() if r["step"] <= step]
        with atomic_write(self.path) as tmp, open(tmp, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(self.fields)
            writer.writerows([[_fmt(int(r[k]) if k in ("step", "episode") else r[k]) for k in self.fields]
                              for r in kept])
        return kept


def _fmt(value) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    return str(value)


class Scalars:
    """TensorBoard scalars under ``log_dir``; on resume, events after ``purge_step`` are discarded."""

    def __init__(self, log_dir: Path, purge_step: int | None = None):
        from torch.utils.tensorboard import SummaryWriter  # imports tensorboard: only when training

        self.writer = SummaryWriter(str(log_dir), purge_step=purge_step)

    def add(self, row: dict, step: int) -> None:
        for name, value in row.items():
            if name != "step" and not (isinstance(value, float) and math.isnan(value)):
                self.writer.add_scalar(name, value, step)

    def close(self) -> None:
        self.writer.close()


def table3_line(row: dict, label: str | None = None) -> str:
    name = label or f"{int(row['step']):,}"
    test = (f"| {row['test_reward']:6.2f} | {row['test_tilt']:5.2f} | {row['test_pan']:5.2f} |"
            if "test_reward" in row else "|      – |     – |     – |")
    return f"| {name:>9} | {row['train_reward']:6.2f} | {row['train_tilt']:5.2f} | {row['train_pan']:5.2f} " + test


TABLE3_HEADER = ("| step      | train reward | tilt | pan | test reward | tilt | pan |\n"
                 "|---:|---:|---:|---:|---:|---:|---:|")


def write_records(out_dir: Path, records: dict[str, dict] | None) -> None:
    """Write each ``records`` entry (file name: JSON content) into the run folder ``out_dir``, atomically."""
    for name, content in (records or {}).items():
        with atomic_write(Path(out_dir) / name) as tmp:
            tmp.write_text(json.dumps(content, indent=1))
