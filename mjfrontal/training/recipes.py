"""Recipes: every training run the project ships, as data, and :func:`train`, the one way to run one.

A recipe names its algorithm, its data set, the preset its config starts from and the fields it sets over it,
its stages (a pose trunk fit on the same set first, where it has one) and so its selection split. The command
line (``mjfrontal train --recipe NAME``, ``training/*.py``), the sweep's trials and Python all call
:func:`train`, so the same recipe, seed and overrides give the same run, bit for bit::

    from mjfrontal.training import train
    train("sim2real")              # the main job: `MUJOCO_GL=egl python training/train_dqn.py`
    train("smoke", out="runs/try")  # a few hundred steps on the built-in heads

A run folder records its recipe (``recipe.json``), so ``train(resume=True, out=...)`` needs nothing else.
"""
from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..data.crops import CROPS
from ..data.sources import DATASETS

ALGORITHMS = ("dqn", "ppo", "pose")
TRUNK_FILE = "trunk.safetensors"  # the recipe's first stage, in the run folder
RECIPE_FILE = "recipe.json"
MEMBER_SUMMARY = "summary.json"  # an ensemble's member that finished: its run's summary


@dataclass(frozen=True)
class Recipe:
    """One training run as data.

    :param name: the recipe's name (``mjfrontal train --recipe NAME``)
    :param summary: one line: what it trains, for ``--help`` and the docs
    :param algorithm: ``dqn`` (:func:`~mjfrontal.training.dqn.train_dqn`), ``ppo``
        (:func:`~mjfrontal.training.ppo.train_ppo`) or ``pose`` (:func:`~mjfrontal.training.pose.train_pose`)
    :param dataset: the faces it trains on: ``sim2real``, ``synthetic`` or ``hpid`` (the real faces: a path)
    :param preset: the algorithm's preset the config starts from
    :param config: config fields set over the preset
    :param trunk: the first stage's :class:`~mjfrontal.agents.pose.PoseConfig` fields: a pose regressor fit on
        the same set (seeded by the run's seed), whose weights start the DQN (``init_from``); None: no such stage
    :param crop: the crops: at the annotated (or, for the sim-to-real set, the studio's) boxes, or at the face
        detector's boxes on each frame
    :param capture: :class:`~mjfrontal.data.synthetic.capture.Capture` fields set over the sim-to-real set's
        (``SIM2REAL_CAPTURE``): how its procedural heads are photographed (a ``sim2real`` data set only)
    :param threads: torch threads of a pose recipe (a DQN or PPO config carries its own)
    :param members: DQN runs of this recipe, each with its own seed (its trunk's too), whose Q-networks make
        one agent greedy on their mean Q-value (:mod:`~mjfrontal.agents.ensemble`); seed s has the member
        seeds ``members * (s - 1) + 1`` to ``members * s``. 1: a single run
    :param mirror: the ensemble flies its mirror average (:mod:`~mjfrontal.agents.mirror`, rule 24-9): its file
        says ``mirror=true``
    """
    name: str
    summary: str
    algorithm: str = "dqn"
    dataset: str = "sim2real"
    preset: str = "default"
    config: Mapping[str, object] = field(default_factory=dict)
    trunk: Mapping[str, object] | None = None
    crop: str = "annotated"
    capture: Mapping[str, object] = field(default_factory=dict)
    threads: int = 1
    members: int = 1
    mirror: bool = False

    def __post_init__(self):
        object.__setattr__(self, "config", dict(self.config))  # a copy: the recipe is not changed through it
        object.__setattr__(self, "capture", dict(self.capture))
        if self.trunk is not None:
            object.__setattr__(self, "trunk", dict(self.trunk))
        bad = [f"{name}={getattr(self, name)!r} (expected one of {choices})"
               for name, choices in (("algorithm", ALGORITHMS), ("dataset", DATASETS), ("crop", CROPS))
               if getattr(self, name) not in choices]
        if self.trunk is not None and self.algorithm != "dqn":
            bad.append(f"trunk with algorithm={self.algorithm!r} (a pose trunk starts a DQN)")
        if self.crop == "detector" and self.dataset == "synthetic":
            bad.append("crop='detector' with dataset='synthetic' (the detector crops the HPID's frames or the "
                       "sim-to-real set's)")
        if not isinstance(self.members, int) or isinstance(self.members, bool) or self.members < 1:
            bad.append(f"members={self.members!r} (expected an integer >= 1)")
        elif self.members > 1 and self.algorithm != "dqn":
            bad.append(f"members={self.members} with algorithm={self.algorithm!r} (an ensemble is of DQNs)")
        if not isinstance(self.mirror, bool):
            bad.append(f"mirror={self.mirror!r} (expected True or False)")
        elif self.mirror and self.members < 2:
            bad.append(f"mirror=True with members={self.members} (the mirror average is an ensemble's)")
        if self.capture and self.dataset != "sim2real":
            bad.append(f"capture with dataset={self.dataset!r} (the capture photographs the sim-to-real set)")
        if bad:
            raise ValueError(f"invalid recipe {self.name!r}: " + ", ".join(bad))
        if self.capture:
            self.sim2real_spec()  # a bad capture field fails here, naming it

    def sim2real_spec(self):
        """The sim-to-real set's :class:`~mjfrontal.data.sim2real.Sim2RealSpec`, with this recipe's capture."""
        from ..data.sim2real import SIM2REAL_CAPTURE, Sim2RealSpec

        try:
            return Sim2RealSpec(capture=dataclasses.replace(SIM2REAL_CAPTURE, **self.capture), crop=self.crop)
        except TypeError as exc:
            raise ValueError(f"invalid recipe {self.name!r}: capture {sorted(self.capture)}: {exc}") from None

    def replace(self, **changes) -> Recipe:
        return dataclasses.replace(self, **changes)

    def member_seeds(self, seed: int) -> tuple[int, ...]:
        """The seeds of the runs that make seed ``seed`` of this recipe (``(seed,)`` for a single run)."""
        return tuple(range(self.members * (seed - 1) + 1, self.members * seed + 1)) if self.members > 1 else (seed,)

    @property
    def stages(self) -> tuple[str, ...]:
        return ("pose", "dqn") if self.trunk is not None else (self.algorithm,)

    def make_config(self, seed: int | None = None, **overrides):
        """The algorithm's config: the preset, the recipe's fields, then ``overrides`` (and ``seed``)."""
        fields = {**self.config, **overrides, **({} if seed is None else {"seed": seed})}
        if self.algorithm == "dqn":
            from .config import check_freeze, get_preset

            config = get_preset(self.preset, **fields)
            if self.trunk is None or "init_from" in fields:  # else the trunk stage gives init_from
                check_freeze(config)
            if config.select_on == "test" and self.dataset == "hpid":
                raise ValueError(f"recipe {self.name!r} picks its checkpoint on the test split, which is the exam "
                                 "on the real HPID (persons 11-15): train on the HPID with a recipe that selects on "
                                 "train, e.g. --recipe default")
            return config
        if self.algorithm == "ppo":
            from .ppo import get_ppo_preset

            return get_ppo_preset(self.preset, **fields)
        from ..agents.pose import PoseConfig

        return PoseConfig(**fields)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


# the main job flies the quadrotor; its evaluations replay the same frames (the flown billboard's, to the bit)
_MAIN_JOB_CONFIG: dict[str, object] = {
    "select_on": "test", "augment_shift": 4, "freeze": "convolutions", "total_steps": 37_500, "eval_every": 12_500,
    "average": True, "backend": "mujoco", "eval_backend": "lookup"}


def _main_job(name: str, summary: str, config: dict | None = None, trunk_epochs: int = 12,
              **changes: Any) -> Recipe:
    """The main job's recipe (a pose trunk of ``trunk_epochs`` epochs, then the DQN) with ``config`` over its
    config and ``changes``."""
    return Recipe(name, summary, config={**_MAIN_JOB_CONFIG, **(config or {})}, trunk={"epochs": trunk_epochs},
                  **changes)


# rule 24-1's landmark fit on the real persons 1-10 at pan 0 (docs/sim2real-recipe.md), and the main job's
# geometry before rule 24-4, as fields over the main job's capture
_LANDMARK_GEOMETRY: dict[str, object] = {"head_pitch": 14.0, "box_raise": 0.06, "box_scale": 0.95}
_FORMER_GEOMETRY: dict[str, object] = {"head_pitch": 0.0, "box_raise": 0.09, "box_scale": 1.0}
# rule 24-5: tilt_gain x (reading at the pan - reading at pan 0) of rule 24-4's trunks on the real persons 1-10
_PAN_PITCH_24_5 = [-23.5, -30.5, -28.0, -20.5, -8.0, 0.0, 0.0, -7.0, -13.0, -23.5, -23.5, -23.0, -19.0]

RECIPES: dict[str, Recipe] = {r.name: r for r in (
    _main_job("sim2real", "the main job (rules 24-7 and 24-9): three members, each a pose trunk, then the DQN, on "
              "the sim-to-real set alone (no real pixel), its held-out procedural persons picking the checkpoint; "
              "one agent greedy on the mirror average of their mean Q-value", members=3, mirror=True),
    _main_job("sim2real-24-7", "the main job before rule 24-9: its three members' mean Q-value, not mirrored "
              "(made sim2real-dqn-v4)", members=3),
    _main_job("sim2real-24-1", "the main job on rule 24-1's landmark geometry: label 0 seen from 14 deg below "
              "(the camera lowered), the box re-placed (not adopted; docs/sim2real-recipe.md)",
              capture=_LANDMARK_GEOMETRY),
    _main_job("sim2real-24-2", "the main job on rule 24-2's geometry: rule 24-1's with the head pitched 14 deg "
              "chin up in its own frame, so that profiles roll instead of being seen from below (not adopted)",
              capture={**_LANDMARK_GEOMETRY, "pitch_frame": "head"}),
    _main_job("sim2real-24-3", "the main job on rule 24-3's geometry: rule 24-1's with the pitch the network asks "
              "for, 28 deg (the camera lowered; not adopted)", capture={**_LANDMARK_GEOMETRY, "head_pitch": 28.0}),
    _main_job("sim2real-24-4", "one member of the main job: rule 24-1's geometry with the pitch at which the "
              "final tilt's bias crosses zero on persons 1-10, 20 deg (adopted; the main job until rule 24-7)",
              capture={**_LANDMARK_GEOMETRY, "head_pitch": 20.0}),
    _main_job("sim2real-24-5", "the main job on rule 24-5's geometry: rule 24-4's with a pitch per pan, where "
              "rule 24-4's trunks read the real persons 1-10 of label tilt 0 at tilt 0 (not adopted)",
              capture={**_LANDMARK_GEOMETRY, "head_pitch": 20.0, "pan_pitch": _PAN_PITCH_24_5}),
    _main_job("sim2real-24-6", "the main job on rule 24-4's geometry keeping its checkpoints' average whatever "
              "its held-out reward (rule 24-6; not adopted)", config={"keep_average": True},
              capture={**_LANDMARK_GEOMETRY, "head_pitch": 20.0}),
    _main_job("sim2real-24-8", "rule 24-7's three members, each a third of the work: a 4-epoch trunk, then 12.5k "
              "DQN steps, its one checkpoint kept (rule 24-8)", members=3, trunk_epochs=4,
              config={"total_steps": 12_500, "eval_every": 12_500, "average": False}),
    _main_job("sim2real-detector", "the main job before rule 24-4 on the face detector's crops of the sim-to-real "
              "set's frames, to fly on the detector's crops of real frames (no real pixel)", crop="detector",
              capture=_FORMER_GEOMETRY),
    Recipe("default", "the DQN's first run on a CPU (75k steps) on the real HPID persons 1-10, best on train",
           dataset="hpid"),
    Recipe("paper", "the authors' DQN setting (800k steps) on the real HPID, best on train", dataset="hpid",
           preset="paper"),
    Recipe("synthetic", "the default DQN run on the built-in procedural heads", dataset="synthetic"),
    Recipe("smoke", "a few hundred DQN steps on the built-in procedural heads (for tests)", dataset="synthetic",
           preset="smoke"),
    Recipe("hpid-trunk", "the default DQN run on the real HPID from sim2real-pose-v1's trunk, convolutions "
           "frozen (the ten-seed table)", dataset="hpid",
           config={"init_from": "models/sim2real-pose-v1.safetensors", "freeze": "convolutions"}),
    Recipe("detector", "the DQN on the HPID cropped at the face detector's boxes (37.5k steps)", dataset="hpid",
           crop="detector", config={"total_steps": 37_500, "eval_every": 12_500}),
    Recipe("ppo", "PPO (commanded tilt/pan rates) on the live procedural 3D heads", algorithm="ppo",
           dataset="synthetic"),
    Recipe("ppo-hpid", "PPO on the real HPID billboard, trunk from the shipped DQN", algorithm="ppo",
           dataset="hpid", config={"init_from": "models/dqn-default-hpid.safetensors"}),
    Recipe("ppo-sim2real", "PPO on randomised live heads from sim2real-pose-v1's trunk (no real pixel)",
           algorithm="ppo", dataset="synthetic",
           config={"look_strength": 1.0, "init_from": "models/sim2real-pose-v1.safetensors", "total_steps": 100_000,
                   "eval_every": 20_000}),
    Recipe("ppo-smoke", "a few hundred PPO steps on the lookup twin (for tests)", algorithm="ppo",
           dataset="synthetic", preset="smoke"),
    Recipe("pose", "the paper's pose regressor baseline on the real HPID (40 epochs)", algorithm="pose",
           dataset="hpid", threads=2),
    Recipe("pose-synthetic", "the pose regressor on the built-in procedural heads", algorithm="pose",
           dataset="synthetic", threads=2),
    Recipe("pose-detector", "the pose regressor on the HPID cropped at the face detector's boxes, shift 6",
           algorithm="pose", dataset="hpid", crop="detector", config={"shift": 6, "seed": 1}),
)}


def get_recipe(recipe: str | Recipe) -> Recipe:
    if isinstance(recipe, Recipe):
        return recipe
    if recipe not in RECIPES:
        raise ValueError(f"unknown recipe {recipe!r}: expected one of {sorted(RECIPES)}")
    return RECIPES[recipe]


def default_out(recipe: Recipe) -> Path:
    return Path("runs") / recipe.name


def recorded_recipe(out: str | os.PathLike) -> dict | None:
    """What ``out/recipe.json`` says the run is (recipe, seed, data, overrides), or None without one."""
    path = Path(out) / RECIPE_FILE
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
        return {"recipe": Recipe(**record["recipe"]), "seed": record["seed"], "overrides": record["overrides"]}
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path} is not a recipe record ({exc}); delete the run folder or give --recipe") from None


def load_data(recipe: Recipe, hpid: str | os.PathLike | None = None, cache_dir=None, progress: bool = True):
    """The recipe's training faces, and the real HPID to score beside them for information (a sim-to-real
    recipe given a path; else None). ``hpid`` or $MJFRONTAL_HPID is read once, here."""
    from ..data.hpid import HPIDError, load_hpid, resolve_path

    path = resolve_path(hpid)
    if recipe.dataset == "hpid":
        if path is None:
            raise HPIDError(f"recipe {recipe.name!r} trains on the real HPID: give --hpid PATH (or set "
                            "$MJFRONTAL_HPID), or --dataset synthetic for the built-in heads")
        return load_hpid(path, cache_dir=cache_dir, progress=progress, crop=recipe.crop), None
    if recipe.dataset == "sim2real":
        from ..data.sim2real import sim2real_faces

        faces = sim2real_faces(recipe.sim2real_spec(), cache_dir=cache_dir, workers=2, progress=progress)
        real = None if path is None else load_hpid(path, cache_dir=cache_dir, progress=progress, crop=recipe.crop)
        return faces, real
    from ..data.synthetic.dataset import load_synthetic

    return load_synthetic(cache_dir=cache_dir, progress=progress), None


def train(recipe: str | Recipe | None = None, *, seed: int | None = None, out: str | os.PathLike | None = None,
          hpid: str | os.PathLike | None = None, dataset: str | None = None, cache_dir=None,
          resume: bool = False, progress: bool = True, **overrides) -> dict:
    """Run ``recipe`` (a name of :data:`RECIPES` or a :class:`Recipe`; default ``sim2real``, the main job, or on
    ``resume`` the one the run folder records) into the folder ``out``.

    :param seed: the run's seed (default: the preset's); the trunk stage is seeded by it too
    :param out: the run folder (default ``runs/<recipe>``; for a pose recipe, the weights file
        ``runs/<recipe>.safetensors``)
    :param hpid: the HPID folder (default ``$MJFRONTAL_HPID``): trained on by an ``hpid`` recipe, scored for
        information only by ``sim2real``; never a reason to change the data set
    :param dataset: another data set for the recipe (``--dataset``)
    :param resume: continue the run in ``out`` (its ``recipe.json`` names the recipe unless one is given)
    :param overrides: config fields set over the recipe's (``total_steps=...``)
    :return: the algorithm's summary of the run
    """
    if resume and out is not None and (record := recorded_recipe(out)) is not None:
        recipe = record["recipe"] if recipe is None else recipe
        seed = record["seed"] if seed is None else seed
        overrides = {**record["overrides"], **overrides}
    recipe = get_recipe("sim2real" if recipe is None else recipe)
    if dataset is not None and dataset != recipe.dataset:
        recipe = recipe.replace(dataset=dataset)
    if recipe.algorithm == "pose":
        out = Path(out) if out is not None else default_out(recipe).with_suffix(".safetensors")
    else:
        out = Path(out) if out is not None else default_out(recipe)
    stage_trunk = recipe.trunk is not None and "init_from" not in overrides
    config = recipe.make_config(seed, **overrides)  # bad settings fail before the data loads
    if recipe.members > 1:
        if not (resume and (out / "config.json").is_file()):
            return _train_members(recipe, config.seed, out, resume, overrides, hpid=hpid, cache_dir=cache_dir,
                                  progress=progress)
        recipe = recipe.replace(members=1, mirror=False)  # the folder holds one run: resume it
    _check_out(recipe, out, resume, stage_trunk)
    faces, real = load_data(recipe, hpid, cache_dir, progress)
    return _run(recipe, config, seed, out, resume, stage_trunk, faces, real, overrides, progress)


def _run(recipe: Recipe, config, seed: int | None, out: Path, resume: bool, stage_trunk: bool, faces, real,
         overrides: dict, progress: bool) -> dict:
    """One run of ``recipe`` on data already loaded, into the checked folder ``out``."""
    if recipe.algorithm == "pose":
        from .config import torch_threads
        from .pose import train_pose

        with torch_threads(recipe.threads):
            return train_pose(config, faces, out, progress=progress)
    if recipe.algorithm == "ppo":
        from .ppo import train_ppo

        return train_ppo(config, faces, out, progress=progress, records=_record(recipe, seed, overrides))
    from .dqn import train_dqn

    resuming = resume and (out / "config.json").exists()
    if stage_trunk:  # a run past its trunk stage resumes from its own (train_dqn checks the config it recorded)
        trunk = out / TRUNK_FILE if resuming else _fit_trunk(recipe, config, faces, out, progress)
        config = config.replace(init_from=str(trunk))
    return train_dqn(config, faces, out, resume=resuming, progress=progress, real_faces=real,
                     new_run_checked=not resuming, records=_record(recipe, seed, overrides))


def _train_members(recipe: Recipe, seed: int, out: Path, resume: bool, overrides: dict, hpid, cache_dir,
                   progress: bool) -> dict:
    """An ensemble recipe: each member a run of its own in ``out/member<i>``, one after another (a member that
    finished is not run again on ``resume``), then their ``best.safetensors`` as one ensemble,
    ``out/best.safetensors``."""
    from ..agents.ensemble import ensemble_qnets
    from ..files import check_output_dir
    from .checkpoint import list_checkpoints
    from .logs import write_records

    check_output_dir(out, "--out")
    if not resume and any(list_checkpoints(folder) for folder in out.glob("member*")):
        raise FileExistsError(f"{out} already holds a run: resume it (--resume) or choose another folder")
    if resume and not (out / RECIPE_FILE).is_file():
        raise FileNotFoundError(f"cannot resume: no {out / RECIPE_FILE} or {out / 'config.json'} (no run was "
                                f"started in {out})")
    out.mkdir(parents=True, exist_ok=True)
    write_records(out, _record(recipe, seed, overrides))
    member, seeds, summaries, loaded = recipe.replace(members=1, mirror=False), recipe.member_seeds(seed), [], None
    stage_trunk = member.trunk is not None and "init_from" not in overrides
    for i, member_seed in enumerate(seeds, 1):
        folder = out / f"member{i}"
        done = folder / MEMBER_SUMMARY
        if not done.is_file():
            resuming = folder.is_dir()
            _check_out(member, folder, resuming, stage_trunk)
            loaded = loaded or load_data(member, hpid, cache_dir, progress)  # once for all the members
            faces, real = loaded
            summary = _run(member, member.make_config(member_seed, **overrides), member_seed, folder, resuming,
                           stage_trunk, faces, real, overrides, progress)
            write_records(folder, {MEMBER_SUMMARY: json.loads(json.dumps(summary, default=str))})
        summaries.append(json.loads(done.read_text()))
    best = ensemble_qnets([out / f"member{i}" / "best.safetensors" for i in range(1, recipe.members + 1)],
                          out / "best.safetensors", recipe.mirror, recipe=recipe.name, seed=seed,
                          member_seeds=",".join(map(str, seeds)))
    return {"out_dir": str(out), "members": summaries, "best": str(best), "mirror": recipe.mirror}


def _check_out(recipe: Recipe, out: Path, resume: bool, stage_trunk: bool) -> None:
    """The run folder's checks, once, before any data loads: writable, and a new run where one is started
    (:func:`~mjfrontal.training.dqn.check_new_run`, before the trunk stage and before recipe.json is written)."""
    from ..files import check_output, check_output_dir

    if recipe.algorithm == "pose":
        check_output(out, "--out", (".safetensors",))
        return
    check_output_dir(out, "--out")
    if resume and (out / "config.json").exists():
        return  # train_dqn checks the run it resumes
    if resume and not (stage_trunk and out.is_dir()):
        raise FileNotFoundError(f"cannot resume: no {out / 'config.json'} (no run was started in {out})")
    if recipe.algorithm == "dqn":  # a new run, or one stopped in its trunk stage
        from .dqn import check_new_run

        check_new_run(out)


def _fit_trunk(recipe: Recipe, config, faces, out: Path, progress: bool) -> Path:
    """The recipe's first stage: the pose regressor of ``faces``' train split, seeded by the run's seed, on the
    DQN's pinned torch threads (no result depends on the cores). Reused when the run folder has it, resumed
    from its last epoch when a run was stopped in it."""
    from ..agents.pose import PoseConfig
    from .trunk import pose_trunk

    assert recipe.trunk is not None  # a recipe with a trunk stage
    trunk_config = PoseConfig(**{**recipe.trunk, "seed": config.seed})
    return pose_trunk(faces, out / TRUNK_FILE, trunk_config, progress=progress,
                      threads=config.resolved().torch_threads)


def _record(recipe: Recipe, seed: int | None, overrides: dict) -> dict[str, dict]:
    """What the run folder records of its recipe (``recipe.json``), read back by :func:`recorded_recipe`."""
    return {RECIPE_FILE: {"recipe": recipe.to_dict(), "seed": seed, "overrides": overrides}}
