"""Seeds x presets of DQN training through Ray Tune (the ``sweep`` extra): on this machine's local Ray, or on a
cluster when given its address. Each trial is one :func:`train_dqn` run in ``out_dir/<preset>-seed<N>``; its
Table III rows are collected into one table:

  out_dir/sweep.csv      every Table III row of every trial (preset, seed, step, train/test reward/tilt/pan)
  out_dir/summary.md     per preset: mean +- std over the seeds at each checkpoint step, and of each trial's
                         best checkpoint (chosen on the train split, as the paper did)

A trial whose run folder is complete is read back, not retrained; an unfinished one resumes from its last
checkpoint. The same seed gives the same trial as ``mjfrontal train --seed N``, bit for bit.
"""
from __future__ import annotations

import csv
import os
import time
from pathlib import Path

import numpy as np

from ..extras import require
from ..files import atomic_write, check_output_dir
from .config import check_freeze, get_preset
from .logs import TABLE3_FIELDS

METRICS = TABLE3_FIELDS[1:]
SWEEP_FIELDS = ("preset", "seed") + TABLE3_FIELDS


def _trial(params: dict) -> None:
    """One Ray Tune trial: train (or resume, or read back) one seed of one preset; reports its best row."""
    from ray import tune

    from ..data import load_faces
    from .dqn import train_dqn
    from .logs import CsvTable

    config = get_preset(params["preset"], seed=params["seed"], **params["overrides"])
    out = Path(params["out_dir"]) / f"{params['preset']}-seed{params['seed']}"
    table = out / "table3.csv"
    done = table.exists() and any(int(r["step"]) == config.total_steps for r in CsvTable(table, TABLE3_FIELDS).rows())
    if not done:
        faces = load_faces(hpid=params["hpid"], dataset=params["dataset"], cache_dir=params["cache_dir"],
                           progress=False)
        from .checkpoint import list_checkpoints  # (a trial killed before its first checkpoint starts again)

        train_dqn(config, faces, out, resume=bool(list_checkpoints(out)), progress=False)
    rows = CsvTable(table, TABLE3_FIELDS).rows()
    best = max((r for r in rows if r["step"] > 0), key=lambda r: r["train_reward"])
    tune.report({"best_" + k: v for k, v in best.items()})


def run_sweep(presets: list[str], seeds: list[int], out_dir: str | os.PathLike, *, hpid: str | None = None,
              dataset: str | None = None, cache_dir: str | None = None, overrides: dict | None = None,
              address: str | None = None, max_concurrent: int | None = None, cpus_per_trial: float = 1.0) -> dict:
    """Run every (preset, seed) as a Ray Tune trial and collect their Table III rows (see the module doc).

    ``address``: a Ray cluster ("ray://host:10001" or "auto"); None starts a local Ray on this machine's CPUs.
    ``overrides``: DQNConfig fields set in every trial (e.g. total_steps, eval_episodes, backend).
    Returns {"rows": every Table III row with preset and seed, "summary": the markdown of summary.md}.
    Without Ray Tune installed: :class:`~mjfrontal.extras.MissingExtraError`, naming the sweep extra.
    """
    if not presets or not seeds:
        raise ValueError(f"a sweep needs at least one preset and one seed, got presets={presets}, seeds={seeds}")
    overrides = dict(overrides or {})
    if hpid is None and dataset != "synthetic":
        hpid = os.environ.get("MJFRONTAL_HPID")  # read here: a cluster's workers may not share this env
    for preset in presets:  # bad presets or overrides fail here, not inside a worker, and before Ray is imported
        check_freeze(get_preset(preset, seed=seeds[0], **overrides))
    out = check_output_dir(out_dir, "out_dir").resolve()
    ray = require("ray", "sweep", "the sweep")
    tune = require("ray.tune", "sweep", "the sweep")
    out.mkdir(parents=True, exist_ok=True)
    started_ray = not ray.is_initialized()
    if started_ray:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        space = {"preset": tune.grid_search(list(presets)), "seed": tune.grid_search(list(seeds)),
                 "overrides": overrides, "out_dir": str(out), "hpid": None if hpid is None else str(Path(hpid).resolve()),
                 "dataset": dataset, "cache_dir": None if cache_dir is None else str(Path(cache_dir).resolve())}
        tuner = tune.Tuner(tune.with_resources(_trial, {"cpu": cpus_per_trial}), param_space=space,
                           tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent),
                           run_config=tune.RunConfig(name=time.strftime("tune-%Y%m%d-%H%M%S"),
                                                     storage_path=str(out / "ray"), verbose=1))
        grid = tuner.fit()
        errors = [r.error for r in grid if r.error is not None]
        if errors:
            raise RuntimeError(f"{len(errors)} sweep trial(s) failed; the first: {errors[0]}")
    finally:
        if started_ray:
            ray.shutdown()
    return collect(out, presets, seeds)


def collect(out_dir: str | os.PathLike, presets: list[str], seeds: list[int]) -> dict:
    """Write sweep.csv and summary.md from the trials' run folders."""
    from .logs import CsvTable

    out = Path(out_dir)
    rows = []
    for preset in presets:
        for seed in seeds:
            table = out / f"{preset}-seed{seed}" / "table3.csv"
            if not table.exists():
                raise FileNotFoundError(f"sweep trial {preset} seed {seed} has no {table}")
            rows += [{"preset": preset, "seed": seed, **r} for r in CsvTable(table, TABLE3_FIELDS).rows()]
    with atomic_write(out / "sweep.csv") as tmp, open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, SWEEP_FIELDS)
        writer.writeheader()
        writer.writerows([{k: (int(v) if k in ("seed", "step") else v) for k, v in r.items()} for r in rows])
    summary = summarize(rows, presets, seeds)
    (out / "summary.md").write_text(summary + "\n")
    return {"rows": rows, "summary": summary}


def _mean_std(values) -> str:
    values = np.asarray(values, dtype=float)
    return f"{values.mean():.2f} ± {values.std(ddof=1) if len(values) > 1 else 0.0:.2f}"


def summarize(rows: list[dict], presets: list[str], seeds: list[int]) -> str:
    """Markdown: per preset and checkpoint step (and for the best checkpoints), mean ± std over the seeds."""
    lines = [f"{len(seeds)} seeds ({', '.join(map(str, seeds))}); mean ± std (sample std) over the seeds.", "",
             "| preset | checkpoint | train reward | train tilt (°) | train pan (°) | test reward | test tilt (°) | "
             "test pan (°) |", "|---|---|---|---|---|---|---|---|"]
    for preset in presets:
        mine = [r for r in rows if r["preset"] == preset]
        steps = sorted({int(r["step"]) for r in mine if r["step"] > 0})
        groups = [(f"step {s:,}", [r for r in mine if int(r["step"]) == s]) for s in steps]
        best = []
        for seed in seeds:
            trained = [r for r in mine if r["seed"] == seed and r["step"] > 0]
            best.append(max(trained, key=lambda r: r["train_reward"]))
        groups.append(("best on train", best))
        for label, group in groups:
            cells = [_mean_std([r[m] for r in group]) for m in METRICS]
            lines.append(f"| {preset} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
