"""Command line of training, shared by ``mjfrontal train`` and the ``training/*.py`` scripts: it picks a recipe
(:mod:`mjfrontal.training.recipes`), turns the flags given into config fields and calls
:func:`~mjfrontal.training.recipes.train`. Every config field of the three algorithms has its flag, derived
from the dataclasses, so nothing here decides a setting."""
from __future__ import annotations

import argparse
import dataclasses
import math
import shlex
import sys
from pathlib import Path

from ..agents.extractors import FREEZE
from ..arguments import TargetAction, parsed, run_command, seed
from ..data.sources import DATASETS
from ..envs.backends import BACKENDS
from ..envs.reward import VARIANTS
from ..fields import Rule
from .recipes import RECIPES, Recipe, default_out, get_recipe, recorded_recipe, train

DESCRIPTION = ("Train a recipe (mjfrontal.training.recipes): its data set, its config and its stages. The "
               "default, sim2real, is the main job: a pose trunk, then the paper's DQN, on the sim-to-real set "
               "alone, its held-out procedural persons picking the checkpoint. Each config field's flag sets it "
               "over the recipe's value.")
ALIASES = {"torch_threads": ["--threads"], "target": ["--shot"], "look_strength": ["--randomize"]}
CHOICES = {"backend": BACKENDS, "eval_backend": BACKENDS, "reward": VARIANTS, "freeze": FREEZE,
           "select_on": ("train", "test"), "head_motion": ("turn", "random_walk")}
HELP = {
    "preset": "the preset the recipe's config starts from (paper, default, smoke)",
    "total_steps": "env steps to train for", "eval_every": "steps between checkpoints + evaluations",
    "eval_episodes": "protocol episodes per split (paper: 500)",
    "target": "train for a non-frontal shot: the target tilt and pan (degrees)",
    "torch_threads": "torch threads (the config pins them: no result depends on the cores)",
    "select_on": "the split whose mean reward picks best.safetensors (train; test only where the test split is "
                 "held-out procedural persons)",
    "augment_shift": "DrQ's random shift of the online Q estimate's observations by up to this many pixels",
    "init_from": "start from a Table I network we trained (PATH.safetensors), or none: from scratch; given, it "
                 "replaces the recipe's trunk stage",
    "backend": "the training env's: the drone flown in MuJoCo (mujoco) or the paper's image replay (lookup)",
    "eval_backend": "the evaluations' backend (none: --backend's); the flown billboard's frames are the replay's",
    "freeze": "keep part of the init_from network fixed: its convolutions or its whole trunk",
    "average": "at the end, score the checkpoints' average and keep it when it does at least as well",
    "keep_average": "keep the checkpoints' average whatever its reward (needs --average)",
    "look_strength": "the live heads' per-episode look randomisation strength in [0, 1] (0: the plain render)",
}
SKIP = ("seed", "preset")  # seed: a flag of its own; preset: the recipe's (--preset names a recipe, as it did)


def config_classes() -> dict[str, type]:
    from ..agents.pose import PoseConfig
    from .config import DQNConfig
    from .ppo import PPOConfig

    return {"dqn": DQNConfig, "ppo": PPOConfig, "pose": PoseConfig}


def number_rules() -> dict[str, Rule]:
    """Each number field's range, as the configs check it, so that a flag refuses a bad value as it is parsed."""
    from ..agents.pose import POSE_NUMBER_RULES
    from .config import NUMBER_RULES
    from .ppo import PPO_NUMBER_RULES

    return {**POSE_NUMBER_RULES, **PPO_NUMBER_RULES, **NUMBER_RULES}


def _number(kind: str, rule: Rule | None, optional: bool):
    """An argparse type: an int or finite float within ``rule``, or with ``optional`` the word none."""
    words, ok = rule or ("", lambda v: True)
    expected = ("an integer" if kind == "int" else "a finite number") + (f" {words}" if words else "")
    convert = int if kind == "int" else float

    def parse(text: str):
        if optional and text.lower() == "none":
            return None
        return parsed(text, convert, lambda v: math.isfinite(v) and ok(v),
                      expected + (" or none" if optional and "None" not in words else ""))
    return parse


def _add_field(group, f: dataclasses.Field, flags: list[str]) -> None:
    kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    optional = "None" in kind
    help_ = HELP.get(f.name, f"the config field {f.name}") + " (default: the recipe's)"
    if kind.startswith("bool"):
        group.add_argument(*flags, dest=f.name, action=argparse.BooleanOptionalAction, default=None, help=help_)
    elif kind.startswith("tuple"):
        group.add_argument(*flags, dest=f.name, type=float, nargs=2, action=TargetAction, metavar=("TILT", "PAN"),
                           help=help_)
    elif kind.split()[0] in ("int", "float"):
        group.add_argument(*flags, dest=f.name, type=_number(kind.split()[0], number_rules().get(f.name), optional),
                           default=None, metavar="N", help=help_)
    else:
        choices = CHOICES.get(f.name)
        group.add_argument(*flags, dest=f.name, choices=(*choices, "none") if choices and optional else choices,
                           default=None, metavar=None if choices else f.name.upper(), help=help_)


def add_arguments(parser: argparse.ArgumentParser, default_recipe: str = "sim2real") -> argparse.ArgumentParser:
    parser.add_argument("--recipe", "--preset", dest="recipe", choices=sorted(RECIPES), default=None,
                        help=f"what to train (default {default_recipe}, or on --resume the run's own): "
                             + "; ".join(f"{r.name}: {r.summary}" for r in RECIPES.values()))
    parser.set_defaults(default_recipe=default_recipe)
    parser.add_argument("--seed", type=seed, help="the run's seed (default: the preset's)")
    parser.add_argument("--dataset", choices=DATASETS, help="another data set for the recipe")
    parser.add_argument("--hpid", metavar="PATH",
                        help="the HPID folder; default $MJFRONTAL_HPID. An hpid recipe trains on it; sim2real only "
                             "scores it, at every checkpoint, for information")
    parser.add_argument("--cache-dir", metavar="PATH", help="decoded-image cache (default ~/.cache/mjfrontal)")
    parser.add_argument("--out", metavar="DIR", help="run folder (default runs/<recipe>; a pose recipe: a "
                                                     ".safetensors path)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its last checkpoint (its recipe.json names the recipe)")
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    add_config_arguments(parser)
    return parser


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """A flag per config field of the three algorithms (DQNConfig, PPOConfig, PoseConfig), unset by default."""
    seen: set[str] = set()
    group = parser.add_argument_group("config fields (over the recipe's)")
    for cls in config_classes().values():
        for f in dataclasses.fields(cls):
            if f.name not in seen and f.name not in SKIP:
                seen.add(f.name)
                _add_field(group, f, [f"--{f.name.replace('_', '-')}", *ALIASES.get(f.name, [])])


def given_fields(args: argparse.Namespace) -> dict:
    """The config fields the command line set (``--init-from none`` is None: from scratch)."""
    names = {f.name for cls in config_classes().values() for f in dataclasses.fields(cls)} - set(SKIP)
    given = {name: getattr(args, name) for name in names if getattr(args, name, None) is not None}
    return {k: (None if v == "none" else v) for k, v in given.items()}


def build_parser(prog: str | None = None, default_recipe: str = "sim2real") -> argparse.ArgumentParser:
    return add_arguments(argparse.ArgumentParser(prog=prog, description=DESCRIPTION), default_recipe)


def recipe_of(args: argparse.Namespace) -> tuple[Recipe, int | None, dict]:
    """The recipe the command runs, with the seed and config fields a run was started with: --recipe; on
    --resume without one, the run folder's own (its recipe.json, read here, once); else the command's default."""
    if args.recipe is None and args.resume and args.out and (record := recorded_recipe(args.out)):
        return record["recipe"], record["seed"], record["overrides"]
    return get_recipe(args.recipe or args.default_recipe), None, {}


def recipe_name(args: argparse.Namespace) -> str:
    return recipe_of(args)[0].name


def overrides_of(args: argparse.Namespace, recipe: Recipe | None = None) -> dict:
    """The config fields the flags set, each checked to be a field of the recipe's algorithm."""
    recipe = recipe or recipe_of(args)[0]
    given = given_fields(args)
    foreign = sorted(set(given) - {f.name for f in dataclasses.fields(config_classes()[recipe.algorithm])})
    if foreign:
        flags = ", ".join(f"--{name.replace('_', '-')}" for name in foreign)
        raise ValueError(f"{flags}: not a setting of recipe {recipe.name!r} (a {recipe.algorithm} run)")
    return given


def run(args: argparse.Namespace) -> int:
    recipe, seed, started_with = recipe_of(args)
    summary = train(recipe, seed=seed if args.seed is None else args.seed, out=args.out, hpid=args.hpid,
                    dataset=args.dataset, cache_dir=args.cache_dir, resume=args.resume, progress=args.progress,
                    **{**started_with, **overrides_of(args, recipe)})
    if "members" in summary:  # an ensemble recipe
        what = "the mirror average of their mean Q-value" if summary.get("mirror") else "their mean Q-value"
        print(f"trained {len(summary['members'])} members; run folder {summary['out_dir']}; the agent greedy on "
              f"{what} -> {summary['best']}", file=sys.stderr)
        return 0
    if "steps" not in summary:  # a pose regressor
        print(f"wrote {summary['path']}", file=sys.stderr)
        return 0
    print(f"trained {summary['steps']:,} steps in {summary['seconds'] / 60:.1f} min "
          f"({summary['steps_per_s']:.0f} steps/s); run folder {summary['out_dir']}", file=sys.stderr)
    best = summary.get("best")
    if best:
        which = "the checkpoints' average" if best["step"] is None else f"step {best['step']:,}"
        reward = f" (mean reward {best['reward']:.2f})" if "reward" in best else ""
        print(f"best on the {best.get('select_on', 'train')} split: {which}{reward} -> {best['path']}",
              file=sys.stderr)
    return 0


def how_to_go_on(args: argparse.Namespace, command: str, argv: list[str]) -> str:
    """After a stop: the command that resumes the run (``command`` with ``argv`` and --resume), or, with no
    checkpoint yet, that the same command starts it again."""
    from .checkpoint import list_checkpoints

    recipe = recipe_of(args)[0]
    out = args.out or default_out(recipe)
    started = any(list_checkpoints(folder) for folder in (Path(out), *Path(out).glob("member*")))
    if recipe.algorithm != "dqn" or not started:
        return f"{out} has no checkpoint yet: the same command starts the run again"
    again = [*argv, *([] if "--resume" in argv else ["--resume"])]
    return f"{out} resumes from its last checkpoint with: {command} {shlex.join(again)}"


def main(argv: list[str] | None = None, prog: str | None = None, default_recipe: str = "sim2real") -> int:
    parser = build_parser(prog, default_recipe)
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    return run_command(lambda: run(args), parser.prog, (ValueError, FileNotFoundError, FileExistsError),
                       lambda: how_to_go_on(args, parser.prog, argv))
