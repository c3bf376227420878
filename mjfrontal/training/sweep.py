"""Seeds x recipes of DQN training through Ray Tune (the ``sweep`` extra): on this machine's local Ray, or on a
cluster when given its address. Each trial is ``mjfrontal train --recipe R --seed N`` (one
:func:`~mjfrontal.training.recipes.train` call) in ``out_dir/<recipe>-seed<N>``; its Table III rows are
collected into one table:

  out_dir/sweep.csv      every Table III row of every trial (recipe, seed, step, train/test reward/tilt/pan)
  out_dir/summary.md     per recipe: mean +- std over the seeds at each checkpoint step, and of each trial's
                         best checkpoint (on the split its recipe selects on)

A trial whose run folder is complete is read back, not retrained; an unfinished one resumes from its last
checkpoint. A trial is the same run as ``mjfrontal train --recipe R --seed N``, bit for bit, on any machine.
"""
from __future__ import annotations

import csv
import os
import time
from pathlib import Path

import numpy as np

from ..extras import require
from ..files import atomic_write, check_output_dir
from .logs import TABLE3_FIELDS
from .recipes import get_recipe

METRICS = TABLE3_FIELDS[1:]
SWEEP_FIELDS = ("recipe", "seed") + TABLE3_FIELDS


def trial_dir(out_dir: str | os.PathLike, recipe: str, seed: int) -> Path:
    return Path(out_dir) / f"{recipe}-seed{seed}"


def _finished(out: Path, total_steps: int) -> bool:
    from .logs import CsvTable

    table = out / "table3.csv"
    return table.exists() and any(int(r["step"]) == total_steps for r in CsvTable(table, TABLE3_FIELDS).rows())


def _trial(params: dict) -> None:
    """One Ray Tune trial: train (or resume, or read back) one seed of one recipe; reports its best row."""
    from ray import tune

    from .checkpoint import list_checkpoints
    from .logs import CsvTable
    from .recipes import train

    recipe, seed, overrides = get_recipe(params["recipe"]), params["seed"], params["overrides"]
    out = trial_dir(params["out_dir"], recipe.name, seed)
    config = recipe.make_config(seed, **overrides)
    if not _finished(out, config.total_steps):
        train(recipe, seed=seed, out=out, hpid=params["hpid"], dataset=params["dataset"],
              cache_dir=params["cache_dir"], resume=bool(list_checkpoints(out)), progress=False, **overrides)
    rows = CsvTable(out / "table3.csv", TABLE3_FIELDS).rows()
    best = max((r for r in rows if r["step"] > 0), key=lambda r: r[f"{config.select_on}_reward"])
    tune.report({"best_" + k: v for k, v in best.items()})


def run_sweep(recipes: list[str], seeds: list[int], out_dir: str | os.PathLike, *, hpid: str | None = None,
              dataset: str | None = None, cache_dir: str | None = None, overrides: dict | None = None,
              address: str | None = None, max_concurrent: int | None = None, cpus_per_trial: float = 1.0) -> dict:
    """Run every (recipe, seed) as a Ray Tune trial and collect their Table III rows (see the module doc).

    :param recipes: DQN recipes (:data:`~mjfrontal.training.recipes.RECIPES`)
    :param address: a Ray cluster ("ray://host:10001" or "auto"); None starts a local Ray on this machine's CPUs
    :param overrides: config fields set in every trial (e.g. total_steps, eval_episodes, backend); a relative
        ``init_from`` is made absolute, since a trial runs in a folder of its own
    :return: {"rows": every Table III row with recipe and seed, "summary": the markdown of summary.md}
    Without Ray Tune installed: :class:`~mjfrontal.extras.MissingExtraError`, naming the sweep extra.
    """
    if not recipes or not seeds:
        raise ValueError(f"a sweep needs at least one recipe and one seed, got recipes={recipes}, seeds={seeds}")
    overrides = dict(overrides or {})
    if overrides.get("init_from"):
        overrides["init_from"] = str(Path(overrides["init_from"]).resolve())
    if hpid is None:
        hpid = os.environ.get("MJFRONTAL_HPID")  # read here: a cluster's workers may not share this env
    for name in recipes:  # bad recipes or overrides fail here, not inside a worker, and before Ray is imported
        recipe = get_recipe(name)
        if recipe.algorithm != "dqn":
            raise ValueError(f"recipe {name!r} trains {recipe.algorithm}: the sweep runs DQN recipes")
        recipe.make_config(seeds[0], **overrides)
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
        space = {"recipe": tune.grid_search(list(recipes)), "seed": tune.grid_search(list(seeds)),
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
    return collect(out, recipes, seeds, overrides)


def collect(out_dir: str | os.PathLike, recipes: list[str], seeds: list[int], overrides: dict | None = None) -> dict:
    """Write sweep.csv and summary.md from the trials' run folders."""
    from .logs import CsvTable

    out = Path(out_dir)
    rows = []
    for name in recipes:
        for seed in seeds:
            table = trial_dir(out, name, seed) / "table3.csv"
            if not table.exists():
                raise FileNotFoundError(f"sweep trial {name} seed {seed} has no {table}")
            rows += [{"recipe": name, "seed": seed, **r} for r in CsvTable(table, TABLE3_FIELDS).rows()]
    with atomic_write(out / "sweep.csv") as tmp, open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, SWEEP_FIELDS)
        writer.writeheader()
        writer.writerows([{k: (int(v) if k in ("seed", "step") else v) for k, v in r.items()} for r in rows])
    select = {name: get_recipe(name).make_config(seeds[0], **(overrides or {})).select_on for name in recipes}
    summary = summarize(rows, recipes, seeds, select)
    with atomic_write(out / "summary.md") as tmp:
        tmp.write_text(summary + "\n")
    return {"rows": rows, "summary": summary}


def _mean_std(values) -> str:
    values = np.asarray(values, dtype=float)
    return f"{values.mean():.2f} ± {values.std(ddof=1) if len(values) > 1 else 0.0:.2f}"


def summarize(rows: list[dict], recipes: list[str], seeds: list[int], select: dict[str, str] | None = None) -> str:
    """Markdown: per recipe and checkpoint step (and for the best checkpoints, on the split ``select`` names for
    the recipe, train by default), mean ± std over the seeds."""
    lines = [f"{len(seeds)} seeds ({', '.join(map(str, seeds))}); mean ± std (sample std) over the seeds.", "",
             "| recipe | checkpoint | train reward | train tilt (°) | train pan (°) | test reward | test tilt (°) | "
             "test pan (°) |", "|---|---|---|---|---|---|---|---|"]
    for name in recipes:
        split = (select or {}).get(name, "train")
        mine = [r for r in rows if r["recipe"] == name]
        steps = sorted({int(r["step"]) for r in mine if r["step"] > 0})
        groups = [(f"step {s:,}", [r for r in mine if int(r["step"]) == s]) for s in steps]
        best = []
        for seed in seeds:
            trained = [r for r in mine if r["seed"] == seed and r["step"] > 0]
            best.append(max(trained, key=lambda r: r[f"{split}_reward"]))
        groups.append((f"best on {split}", best))
        for label, group in groups:
            cells = [_mean_std([r[m] for r in group]) for m in METRICS]
            lines.append(f"| {name} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
