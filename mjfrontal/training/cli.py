"""Command line of DQN training, shared by ``training/train_dqn.py`` and ``mjfrontal train``."""
from __future__ import annotations

import argparse
import json
import shlex
import sys
from dataclasses import replace
from pathlib import Path

from ..agents.extractors import FREEZE
from ..arguments import TargetAction, count, run_command, seed
from ..data.sources import DATASETS
from ..envs.backends import BACKENDS
from ..files import check_output_dir
from .config import PRESETS, DQNConfig, get_preset

DESCRIPTION = ("Train the paper's DQN agent on the discrete env (train split), evaluating every --eval-every "
               "steps with the paper's protocol (Table III rows) and keeping the best checkpoint on the train "
               "split (on the held-out procedural persons for the sim-to-real set, the default with no HPID).")


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--preset", choices=sorted(PRESETS), default=None,
                        help="paper: the authors' run (800k steps); default: a faster first run (the default); "
                             "smoke: a few hundred steps")
    parser.add_argument("--total-steps", type=count, metavar="N",
                        help="env steps to train for (overrides the preset)")
    parser.add_argument("--eval-every", type=count, metavar="N", help="steps between checkpoints + evaluations")
    parser.add_argument("--eval-episodes", type=count, metavar="N", help="protocol episodes per split (paper: 500)")
    parser.add_argument("--backend", choices=BACKENDS, help="observation backend (default: lookup)")
    parser.add_argument("--seed", type=seed, help="training seed")
    parser.add_argument("--target", "--shot", type=float, nargs=2, action=TargetAction, metavar=("TILT", "PAN"),
                        help="train for a non-frontal shot: the target tilt and pan (degrees; default 0 0)")
    parser.add_argument("--threads", type=count, metavar="N",
                        help="torch threads (default 1: see DQNConfig.torch_threads)")
    parser.add_argument("--no-bf16", dest="bf16", action="store_false", default=None,
                        help="float32 convolutions even where the CPU has bf16")
    parser.add_argument("--fused", action=argparse.BooleanOptionalAction, default=None,
                        help="fused C++ kernels for batch norm + pool + relu in training (default: on for the "
                             "paper preset where a compiler builds them, off otherwise)")
    parser.add_argument("--td-thread", action=argparse.BooleanOptionalAction, default=None,
                        help="evaluate the double-Q target on a second thread beside the training forward "
                             "(default: on for the paper preset)")
    parser.add_argument("--native", action=argparse.BooleanOptionalAction, default=None,
                        help="each fused update as one C++ call (a torch extension built on first use; the "
                             "same update to the bit; default: with --fused, where it builds)")
    parser.add_argument("--dataset", choices=DATASETS, default=None,
                        help="hpid (--hpid or $MJFRONTAL_HPID), synthetic (the built-in procedural heads) or "
                             "sim2real (the sim-to-real set: 45 procedural persons, the calibrated capture, "
                             "randomised sessions; its held-out persons pick the checkpoint); default: hpid "
                             "when a path is set, else sim2real")
    parser.add_argument("--hpid", metavar="PATH",
                        help="the HPID folder; default $MJFRONTAL_HPID. With --dataset sim2real it is only "
                             "scored, at every checkpoint, for information")
    parser.add_argument("--augment-shift", type=count, metavar="PIXELS",
                        help="DrQ's random shift of the online Q estimate's observations by up to PIXELS "
                             "(targets kept clean, as SVEA; default: 4 on the sim-to-real set, else none)")
    parser.add_argument("--select-on", choices=("train", "test"),
                        help="the split whose mean reward picks best.safetensors (default: train, as the paper; "
                             "test, the held-out procedural persons, for --dataset sim2real)")
    parser.add_argument("--init-from", metavar="PATH.safetensors|none",
                        help="start the convolutions and hidden dense layers from a Table I network we trained "
                             "(e.g. a pose regressor), or none: from scratch. Default on the sim-to-real set: a "
                             "pose regressor fit on the set first (OUT/trunk.safetensors), its convolutions "
                             "frozen; elsewhere none")
    parser.add_argument("--freeze", choices=FREEZE,
                        help="keep part of the --init-from network fixed: its convolutions (the dense layers are "
                             "trained) or its whole trunk (the Q head alone is trained); default none")
    parser.add_argument("--average", action=argparse.BooleanOptionalAction, default=None,
                        help="at the end, score the average of the checkpoints' weights and keep it as "
                             "best.safetensors when it does at least as well on the selecting split (default: on "
                             "for the sim-to-real recipe, off elsewhere)")
    parser.add_argument("--cache-dir", metavar="PATH", help="decoded-image cache (default ~/.cache/mjfrontal)")
    parser.add_argument("--out", metavar="DIR", help="run folder (default runs/dqn-<preset>)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from its last checkpoint (its config.json is reused)")
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    return parser


def build_parser(prog: str | None = None) -> argparse.ArgumentParser:
    return add_arguments(argparse.ArgumentParser(prog=prog, description=DESCRIPTION))


SIM2REAL_SHIFT = 4  # DrQ's shift on the sim-to-real set: held-out procedural reward 16.84 against 15.84 without
# On the pose trunk, the held-out procedural persons peaked at 25k steps (16.51; 15.41 at 50k, 14.12 at 75k):
# the recipe stops at 37.5k, evaluating every 12.5k
SIM2REAL_STEPS, SIM2REAL_EVERY = 37_500, 12_500
TRUNK_FILE = "trunk.safetensors"  # the sim-to-real recipe's pose regressor, in the run folder

OVERRIDES = {"total_steps": "total_steps", "eval_every": "eval_every", "eval_episodes": "eval_episodes",
             "backend": "backend", "seed": "seed", "target": "target", "threads": "torch_threads", "bf16": "bf16",
             "fused": "fused", "td_thread": "td_thread", "native": "native", "select_on": "select_on",
             "augment_shift": "augment_shift", "init_from": "init_from", "freeze": "freeze", "average": "average"}


def out_dir(args: argparse.Namespace) -> Path:
    return Path(args.out or f"runs/dqn-{args.preset or 'default'}")


def dataset_of(args: argparse.Namespace) -> str:
    """The training set: --dataset, else the sim-to-real set. A configured HPID (--hpid or $MJFRONTAL_HPID)
    never chooses it: training on the real faces takes --dataset hpid."""
    return args.dataset or "sim2real"


def fits_own_trunk(args: argparse.Namespace) -> bool:
    """The sim-to-real recipe with no --init-from: a pose regressor fit on the set first, in run()."""
    return dataset_of(args) == "sim2real" and args.init_from is None and not args.resume


def config_from_args(args: argparse.Namespace) -> DQNConfig:
    """The preset with the command line's overrides; on --resume the run's own config.json is the base."""
    overrides = {field: getattr(args, arg) for arg, field in OVERRIDES.items() if getattr(args, arg) is not None}
    if not args.resume:
        if dataset_of(args) == "sim2real":
            overrides.setdefault("select_on", "test")  # its test split: the held-out procedural persons
            overrides.setdefault("augment_shift", SIM2REAL_SHIFT)
            if fits_own_trunk(args):
                overrides.setdefault("freeze", "convolutions")
                overrides.setdefault("total_steps", SIM2REAL_STEPS)
                overrides.setdefault("eval_every", SIM2REAL_EVERY)
                overrides.setdefault("average", True)
        if overrides.get("init_from") == "none":
            overrides["init_from"] = None
        return get_preset(args.preset or "default", **overrides)
    path = out_dir(args) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"cannot resume: no {path} (no run was started in {path.parent})")
    saved = DQNConfig.from_dict(json.loads(path.read_text()))
    if args.preset is not None and args.preset != saved.preset:
        raise ValueError(f"cannot resume {path.parent} (preset {saved.preset!r}) with --preset {args.preset}")
    return saved.replace(**overrides)


def run(args: argparse.Namespace) -> int:
    from ..data import load_faces
    from .dqn import train_dqn

    config = config_from_args(args)  # bad settings fail before the data loads
    check_output_dir(out_dir(args), "--out")
    if config.freeze != "none" and config.init_from is None and not fits_own_trunk(args):
        raise ValueError(f"argument --freeze: {config.freeze} needs --init-from (the network whose layers it keeps "
                         "fixed); without one, random layers would be frozen")
    dataset, real = dataset_of(args), None
    if dataset == "sim2real":
        from ..data.hpid import load_hpid, resolve_path
        from ..data.sim2real import sim2real_faces

        faces = sim2real_faces(cache_dir=args.cache_dir, workers=2, progress=args.progress)
        path = resolve_path(args.hpid)
        if path is not None:  # scored for information, never selecting
            real = load_hpid(path, cache_dir=args.cache_dir, progress=args.progress)
    else:
        faces = load_faces(hpid=args.hpid, dataset=dataset, cache_dir=args.cache_dir, progress=args.progress)
    if fits_own_trunk(args):  # the recipe's first stage
        from .dqn import check_new_run
        from .config import torch_threads
        from .trunk import TRUNK_CONFIG, pose_trunk

        check_new_run(out_dir(args))
        with torch_threads(config.resolved().torch_threads):  # as the DQN: no result depends on the cores
            trunk = pose_trunk(faces, out_dir(args) / TRUNK_FILE, replace(TRUNK_CONFIG, seed=config.seed),
                               progress=args.progress)
        config = config.replace(init_from=str(trunk))
    summary = train_dqn(config, faces, out_dir(args), resume=args.resume, progress=args.progress, real_faces=real)
    best = summary["best"]
    print(f"trained {summary['steps']:,} steps ({summary['episodes']:,} episodes) in {summary['seconds'] / 60:.1f} min "
          f"({summary['steps_per_s']:.0f} steps/s); run folder {summary['out_dir']}", file=sys.stderr)
    if best:
        which = "the checkpoints' average" if best["step"] is None else f"step {best['step']:,}"
        print(f"best on the {best['select_on']} split: {which} (mean reward {best['reward']:.2f}) -> "
              f"{best['path']}", file=sys.stderr)
    return 0


def how_to_go_on(args: argparse.Namespace, command: str, argv: list[str]) -> str:
    """After a stop: the command that resumes the run (``command`` with ``argv`` and --resume), or, with no
    checkpoint yet, that the same command starts it again."""
    from .checkpoint import list_checkpoints

    out = out_dir(args)
    if not list_checkpoints(out):
        return f"{out} has no checkpoint yet: the same command starts the run again"
    again = [*argv, *([] if "--resume" in argv else ["--resume"])]
    return f"{out} resumes from its last checkpoint with: {command} {shlex.join(again)}"


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    parser = build_parser(prog)
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    return run_command(lambda: run(args), parser.prog, (ValueError, FileNotFoundError, FileExistsError),
                       lambda: how_to_go_on(args, parser.prog, argv))
