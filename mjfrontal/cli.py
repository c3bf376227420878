"""The ``mjfrontal`` command."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import __version__
from .arguments import SEED_MAX, TargetAction, count, non_negative, run_command, seed  # noqa: F401  (re-exported)
from .data.crops import CROPS, FALLBACKS
from .data.sources import DATASETS
from .envs.backends import BACKENDS
from .evaluation.protocol import PAPER_EPISODES, PAPER_SEED, PAPER_STEPS
from .extras import MissingExtraError
from .files import atomic_write, check_output, check_output_dir

VIDEO_SUFFIXES = (".mp4",)  # imageio's FFMPEG writer, libx264 in an MP4 container


def _add_data_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", choices=DATASETS, default=None,
                   help="hpid: the real database (--hpid or $MJFRONTAL_HPID); synthetic: the built-in procedural "
                        "heads (live 3D heads with --backend mujoco). Default: hpid when a path is set, else "
                        "synthetic")
    p.add_argument("--hpid", metavar="PATH", help="the HPID folder (Person01..Person15); default $MJFRONTAL_HPID")
    p.add_argument("--cache-dir", metavar="PATH", help="decoded-image cache; default $MJFRONTAL_CACHE or "
                                                       "~/.cache/mjfrontal")
    p.add_argument("--backend", choices=BACKENDS, default="mujoco",
                   help="mujoco (default): the drone flown and its camera rendered; lookup: image replay "
                        "(the paper's own simulator)")
    p.add_argument("--reward", choices=("reference", "paper"), default="reference",
                   help="bonus variant: the authors' code (default) or Eq. 8 as written")


def _add_task_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--target", type=float, nargs=2, action=TargetAction, default=(0.0, 0.0),
                   metavar=("TILT", "PAN"),
                   help="the shot to take (degrees; default 0 0, frontal); the oracle and the pose-regressor "
                        "controller aim at it")
    p.add_argument("--head-motion", choices=("turn", "random_walk"), default=None,
                   help="a moving subject: the head turns during the episode")
    p.add_argument("--head-speed", type=non_negative, default=5.0, metavar="DEG",
                   help="degrees per step of the head's motion (default 5)")


def _task_kwargs(args: argparse.Namespace) -> dict:
    return {"reward": args.reward, "target": tuple(args.target), "head_motion": args.head_motion,
            "head_speed": args.head_speed}


def _with_stay(agents: list) -> list:
    """Stay rows first: one for the discrete env and one (zero rates) for the continuous env, as needed."""
    from .agents import StayAgent

    agents = [a for a in agents if not isinstance(a, StayAgent)]
    kinds = sorted({bool(getattr(a, "continuous", False)) for a in agents}) or [False]
    stays = [StayAgent(continuous=c) for c in kinds]
    for stay in stays:
        stay.name = "stay (zero rates)" if stay.continuous else "stay"
    return stays + agents


def _dataset_report(faces, splits: list[str], train_persons: int | None) -> dict:
    """What the numbers were measured on: the persons and series, and the series of each split used."""
    from .data.grid import SERIES_PER_PERSON

    by_person = [s for s in ("train", "test") if s in splits]
    series = faces.splits(train_persons) if by_person else {}
    return {"source": faces.source, "persons": faces.n_persons, "series": faces.n_series,
            "series_per_person": SERIES_PER_PERSON,
            "train_persons": len(series["train"]) // SERIES_PER_PERSON if by_person else None,
            "train_persons_given": train_persons is not None,
            "splits": {s: list(series[s]) if s in series else list(range(faces.n_series)) for s in splits}}


def _evaluate(args: argparse.Namespace) -> int:
    import torch

    from .agents import make_agent
    from .data import load_faces
    from .deploy import OnnxAgent  # noqa: F401  (registers make_agent's .onnx loader)
    from .evaluation import as_dicts, bias_table, evaluate, markdown_table

    out = check_output(args.json, "--json")  # before the evaluation, not after it
    torch.set_num_threads(1)  # one observation at a time: a single thread is fastest and leaves the rest free
    agents = [make_agent(spec, tuple(args.target)) for spec in args.agent]  # bad specs fail before the data loads
    if args.baselines:
        agents = _with_stay(agents)
    faces = load_faces(hpid=args.hpid, dataset=args.dataset, cache_dir=args.cache_dir)
    dataset = _dataset_report(faces, args.split, args.train_persons)  # refuses a set with no paper split first
    faces, env_crop, crop_report = _evaluate_crop(args, faces, dataset["splits"])
    results = []
    for agent in agents:
        results += evaluate(agent, splits=tuple(args.split), episodes=args.episodes, seed=args.seed,
                            steps=args.steps, faces=faces, backend=args.backend,
                            train_persons=args.train_persons, continuous=getattr(agent, "continuous", False),
                            every_start=args.every_start, **env_crop, **_task_kwargs(args))
    print(markdown_table(results))
    if args.every_start:
        print("\n" + bias_table(results))
    protocol = "every-start" if args.every_start else "paper"
    report = {"mjfrontal": __version__, "protocol": {"name": protocol, "episodes": args.episodes, "steps": args.steps,
                                                    "seed": args.seed, "backend": args.backend,
                                                    "data": faces.source, **crop_report, **_task_kwargs(args)},
              "dataset": dataset, "results": as_dicts(results)}
    with atomic_write(out) as tmp:
        tmp.write_text(json.dumps(report, indent=2))
    print(f"\nwrote {out}", file=sys.stderr)
    return 0


def _evaluate_crop(args: argparse.Namespace, faces, splits: dict) -> tuple:
    """--crop detector: on the lookup backend the HPID-layout folder's frames cropped at the detector's boxes
    (mjfrontal.data.detected), on the mujoco backend the env's detector mode. (faces, env kwargs, report.)"""
    if args.crop == "annotated":
        return faces, {}, {"crop": "annotated"}
    if args.backend == "mujoco":
        return faces, {"crop": "detector", "fallback": args.fallback}, {"crop": "detector", "fallback": args.fallback}
    from .data.detected import hpid_detections, report
    from .data.hpid import load_hpid
    from .data.sources import layout_folder

    root = layout_folder(faces, args.cache_dir)  # the HPID folder, or the procedural heads' HPID-layout export
    detected = load_hpid(root, args.cache_dir, crop="detector", fallback=args.fallback)
    return detected, {}, {"crop": "detector", **report(hpid_detections(root, args.cache_dir), splits, args.fallback)}


def _track(args: argparse.Namespace) -> int:
    import torch

    from .agents import make_agent
    from .data import load_faces
    from .deploy import OnnxAgent  # noqa: F401  (registers make_agent's .onnx loader)
    from .evaluation.tracking import FIGURE_SUFFIXES, plot_tracking, track, write_tracking_csv

    out = check_output(args.out, "--out", FIGURE_SUFFIXES)
    check_output(out.with_suffix(".csv"), "--out (its CSV)")
    torch.set_num_threads(1)
    agents = [make_agent(spec) for spec in args.agent]
    faces = load_faces(hpid=args.hpid, dataset=args.dataset, cache_dir=args.cache_dir)
    results = [track(agent, args.head_motion, speed, split=args.split, episodes=args.episodes, steps=args.steps,
                     seed=args.seed, faces=faces, backend=args.backend, reward=args.reward)
               for agent in agents for speed in args.head_speed]
    print("| agent | head motion | speed (°/step) | steady |tilt| (°) | steady |pan| (°) |\n|---|---|---:|---:|---:|")
    for r in results:
        print(f"| {r.agent} | {r.head_motion} | {r.head_speed:g} | {r.steady_tilt:.2f} | {r.steady_pan:.2f} |")
    data = "HPID" if faces.heads is None else "procedural heads"
    title = f"{data}, {args.split} persons, {args.backend} backend: the head turns ({args.head_motion})"
    print(f"\nwrote {plot_tracking(results, out, title)} and "
          f"{write_tracking_csv(results, out.with_suffix('.csv'))}", file=sys.stderr)
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from .training.cli import given_fields
    from .training.sweep import run_sweep

    check_output_dir(args.out, "--out")
    seeds = args.seed_list or list(range(1, args.seeds + 1))
    result = run_sweep(args.recipe, seeds, args.out, hpid=args.hpid, dataset=args.dataset,
                       cache_dir=args.cache_dir, overrides=given_fields(args), address=args.address,
                       max_concurrent=args.max_concurrent)
    print(result["summary"])
    print(f"\nwrote {Path(args.out) / 'sweep.csv'} and {Path(args.out) / 'summary.md'}", file=sys.stderr)
    return 0


def _synth_hpid(args: argparse.Namespace) -> int:
    from .data.synthetic import export_hpid

    out = export_hpid(args.out, persons=args.persons, seed=args.seed, workers=args.workers)
    print(f"wrote {args.persons} persons x 2 series x 93 poses in the HPID layout to {out}")
    return 0


def _export_onnx(args: argparse.Namespace) -> int:
    from .agents import make_agent
    from .agents.policies import QNetworkAgent
    from .deploy import export_onnx  # also registers make_agent's .onnx loader

    check_output(args.out, "--out", (".onnx",))
    agent = make_agent(args.agent)
    if not isinstance(agent, QNetworkAgent):
        raise ValueError(f"--agent {args.agent!r} is not a Q-network agent (expected keras:PATH or a DQN .safetensors)")
    print(f"wrote {export_onnx(agent, args.out)}: input obs (1, 64, 64, 3) uint8 RGB, output q_values (1, 5)")
    return 0


def _ensemble(args: argparse.Namespace) -> int:
    from .agents.ensemble import ensemble_qnets

    check_output(args.out, "--out", (".safetensors",))
    what = "mirror average of the mean Q-value" if args.mirror else "mean Q-value"
    print(f"wrote {ensemble_qnets(args.members, args.out, args.mirror)}: greedy on the {what} of "
          f"{len(args.members)} Q-networks")
    return 0


def _video(args: argparse.Namespace) -> int:
    from .agents import make_agent
    from .data import load_faces
    from .deploy import OnnxAgent  # noqa: F401  (registers make_agent's .onnx loader)
    from .envs import FrontalShotContinuousEnv, FrontalShotEnv
    from .evaluation.protocol import start_options
    from .evaluation.video import record_rollout

    if args.backend != "mujoco":
        raise ValueError("videos show the flown scene: --backend must be mujoco")
    check_output(args.out, "--out", VIDEO_SUFFIXES)  # an .avi would get MP4 bytes
    agent = make_agent(args.agent, tuple(args.target))
    faces = load_faces(hpid=args.hpid, dataset=args.dataset, cache_dir=args.cache_dir)
    env_class = FrontalShotContinuousEnv if getattr(agent, "continuous", False) else FrontalShotEnv
    env = env_class(faces=faces, split=args.split, backend="mujoco", max_episode_steps=args.steps,
                    crop=args.crop, fallback=args.fallback, **_task_kwargs(args))
    starts = start_options(env.series_pool, args.episodes, args.seed)  # drawn as the protocol draws them
    print(f"wrote {record_rollout(agent, env, args.out, starts, fps=args.fps)}")
    env.close()
    return 0


def _add_evaluate(sub) -> None:
    ev = sub.add_parser("evaluate", help="the paper's evaluation protocol (Table II) on the train and test split",
                        description="Run agents through the paper's protocol: greedy episodes from starts drawn "
                                    "by numpy.random.RandomState(seed) (series, tilt index, pan index), and print "
                                    "a Table II-style markdown table (mean episode reward, mean |final tilt|, "
                                    "mean |final pan|).")
    ev.add_argument("--agent", action="append", default=[], metavar="SPEC",
                    help="stay | oracle | keras:PATH (the authors' HDF5 weights) | PATH.safetensors (a DQN, "
                         "pose regressor or continuous-control agent we trained: the last runs the continuous "
                         "env) | PATH.onnx; repeatable")
    ev.add_argument("--no-baselines", dest="baselines", action="store_false",
                    help="leave out the Stay rows printed for reference")
    ev.add_argument("--split", nargs="+", choices=("train", "test", "all"), default=["train", "test"])
    ev.add_argument("--train-persons", type=count, default=None,
                    help="persons in the train split (default: the paper's 10 of 15; a data set of another size "
                         "needs it)")
    ev.add_argument("--episodes", type=count, default=PAPER_EPISODES, help="episodes per split (paper: 500; not with "
                                                                   "--every-start)")
    ev.add_argument("--every-start", action="store_true",
                    help="the every-start protocol: one episode from every grid start (tilt x pan) of every series "
                         "of the split instead of --episodes sampled starts; the signed final error (the bias) is "
                         "reported per split and per person either way")
    ev.add_argument("--steps", type=count, default=PAPER_STEPS, help="actions per episode")
    ev.add_argument("--seed", type=seed, default=PAPER_SEED)
    ev.add_argument("--json", default="runs/evaluate.json", metavar="PATH", help="where the JSON report goes")
    ev.add_argument("--crop", choices=CROPS, default="annotated",
                    help="annotated (default): the annotated face box (lookup) or the oracle camera (mujoco); "
                         "detector: the face detector's box on each full frame (lookup) or on the drone camera's "
                         "wide frame (mujoco)")
    ev.add_argument("--fallback", choices=FALLBACKS, default="keep",
                    help="with --crop detector, when no face is found: keep (lookup: the nearest pose's box of the "
                         "series; mujoco: the episode's last box) or blank")
    _add_data_args(ev)
    _add_task_args(ev)
    ev.set_defaults(func=_evaluate)


def _add_train(sub) -> None:
    from .training import cli as train

    tr = sub.add_parser("train", help="train a recipe (default sim2real, the main job; paper, default, smoke, ...)",
                        description=train.DESCRIPTION)
    train.add_arguments(tr)
    tr.set_defaults(func=train.run)


def _add_export_onnx(sub) -> None:
    ex = sub.add_parser("export-onnx", help="export a Q-network agent to ONNX for on-drone inference",
                        description="Write the agent's Q-network with its input preprocessing as one ONNX graph: "
                                    "raw (1, 64, 64, 3) uint8 RGB frames in, 5 Q-values out. Run it with "
                                    "onnxruntime (the deploy extra), or evaluate it with --agent FILE.onnx.")
    ex.add_argument("--agent", required=True, metavar="SPEC", help="keras:PATH or PATH.safetensors (a DQN)")
    ex.add_argument("--out", required=True, metavar="FILE.onnx")
    ex.set_defaults(func=_export_onnx)


def _add_ensemble(sub) -> None:
    en = sub.add_parser("ensemble", help="one agent greedy on the mean Q-value of several trained DQNs",
                        description="Write the Q-networks MEMBER... (each a DQN's .safetensors, e.g. the "
                                    "best.safetensors of runs of other seeds) as one ensemble file, an agent greedy "
                                    "on their mean Q-value: evaluate it with --agent OUT.safetensors.")
    en.add_argument("members", nargs="+", metavar="MEMBER", help="a DQN's .safetensors; at least two")
    en.add_argument("--out", required=True, metavar="FILE.safetensors")
    en.add_argument("--mirror", action="store_true",
                    help="greedy on the mean of the Q-values of the frame and of the frame mirrored left to right, "
                         "left and right swapped (rule 24-9, docs/sim2real-recipe.md)")
    en.set_defaults(func=_ensemble)


def _add_video(sub) -> None:
    vi = sub.add_parser("video", help="record an agent's rollouts in the flown scene as an MP4",
                        description="Fly the agent greedily from protocol-drawn starts in the MuJoCo scene and "
                                    "write an MP4 rendered through dm_control: the drone camera beside a "
                                    "third-person view, pose, action and return written on each frame.")
    vi.add_argument("--agent", required=True, metavar="SPEC", help="as for evaluate")
    vi.add_argument("--out", default="rollout.mp4", metavar="FILE.mp4")
    vi.add_argument("--episodes", type=count, default=3)
    vi.add_argument("--steps", type=count, default=PAPER_STEPS, help="actions per episode")
    vi.add_argument("--split", choices=("train", "test", "all"), default="test")
    vi.add_argument("--seed", type=seed, default=0)
    vi.add_argument("--fps", type=count, default=8)
    vi.add_argument("--crop", choices=CROPS, default="annotated",
                    help="annotated (default): the oracle crop; detector: a face detector on the drone camera's wide "
                         "frame, drawn with its box beside the crop the agent sees")
    vi.add_argument("--fallback", choices=FALLBACKS, default="keep",
                    help="with --crop detector, when no face is found: keep the last box (default) or blank")
    _add_data_args(vi)
    _add_task_args(vi)
    vi.set_defaults(func=_video)


def _add_track(sub) -> None:
    tk = sub.add_parser("track", help="tracking error over time against a moving head (PNG + CSV)",
                        description="Fly agents (discrete or continuous, from their weights) from the protocol's "
                                    "starts while the head turns, and plot the mean absolute tilt/pan error "
                                    "relative to the head at each step; prints the steady-state error (mean "
                                    "of the last 10 steps).")
    tk.add_argument("--agent", action="append", required=True, metavar="SPEC", help="as for evaluate; repeatable")
    tk.add_argument("--head-motion", choices=("turn", "random_walk"), default="turn")
    tk.add_argument("--head-speed", type=non_negative, nargs="+", default=[2.0, 5.0], metavar="DEG",
                    help="head speeds to run, degrees per step (default 2 5)")
    tk.add_argument("--split", choices=("train", "test", "all"), default="test")
    tk.add_argument("--episodes", type=count, default=100)
    tk.add_argument("--steps", type=count, default=40)
    tk.add_argument("--seed", type=seed, default=PAPER_SEED)
    tk.add_argument("--out", default="runs/tracking.png", metavar="FILE.png", help="the figure; the CSV goes "
                                                                                   "beside it")
    _add_data_args(tk)
    tk.set_defaults(func=_track)


def _add_sweep(sub) -> None:
    from .training.cli import add_config_arguments
    from .training.recipes import RECIPES

    sw = sub.add_parser("sweep", help="seeds x recipes of DQN training through Ray Tune (the sweep extra)",
                        description="Train every (recipe, seed) as a Ray Tune trial (each the same run as "
                                    "`mjfrontal train --recipe R --seed N`), on a local Ray or on the cluster at "
                                    "--address, and collect their Table III rows into OUT/sweep.csv and a mean +- "
                                    "std summary (OUT/summary.md). Finished trials are read back, unfinished ones "
                                    "resume.")
    sw.add_argument("--recipe", "--preset", dest="recipe", nargs="+", default=["default"],
                    choices=sorted(r.name for r in RECIPES.values() if r.algorithm == "dqn"),
                    help="recipes to run (default: default)")
    sw.add_argument("--seeds", type=count, default=10, help="seeds 1..N (default 10)")
    sw.add_argument("--seed-list", type=seed, nargs="+", metavar="SEED", help="these seeds instead of 1..N")
    sw.add_argument("--address", help="a Ray cluster address (ray://HOST:10001, or auto); default: local Ray")
    sw.add_argument("--max-concurrent", type=count, metavar="N", help="trials at once (default: as CPUs allow)")
    sw.add_argument("--out", default="runs/sweep", metavar="DIR")
    sw.add_argument("--dataset", choices=DATASETS, default=None, help="another data set for the recipes")
    sw.add_argument("--hpid", metavar="PATH", help="the HPID folder; default $MJFRONTAL_HPID")
    sw.add_argument("--cache-dir", metavar="PATH")
    add_config_arguments(sw)
    sw.set_defaults(func=_sweep)


def _add_synth_hpid(sub) -> None:
    sy = sub.add_parser("synth-hpid", help="write the procedural heads as an HPID-layout folder",
                        description="Render procedural 3D heads into the exact Pointing'04 layout (384x288 JPEGs "
                                    "with the face-box .txt, 2 series x 93 poses per person), readable by --hpid. "
                                    "Person p is subject(seed * 1000 + p). Written atomically: an interrupted "
                                    "export leaves no folder at OUT.")
    sy.add_argument("out", metavar="OUT", help="the folder to create (must not exist, or be empty)")
    sy.add_argument("--persons", type=int, default=15, help="number of persons (1..99, default 15)")
    sy.add_argument("--seed", type=seed, default=0, help="which family of heads (default 0)")
    sy.add_argument("--workers", type=count, default=None, help="render processes (default: one per CPU)")
    sy.set_defaults(func=_synth_hpid)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mjfrontal", description=__doc__.strip() + " Frontal-view drone "
                                     "shooting: simulator, agents and the paper's benchmark.")
    parser.add_argument("--version", action="version", version=f"mjfrontal {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_add_evaluate, _add_train, _add_export_onnx, _add_ensemble, _add_video, _add_track, _add_sweep,
                _add_synth_hpid):
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    errors = (ValueError, KeyError, FileNotFoundError, FileExistsError, RuntimeError, MissingExtraError)
    return run_command(lambda: args.func(args), f"mjfrontal {args.command}", errors,
                       lambda: _after_stop(args, argv))


def _after_stop(args: argparse.Namespace, argv: list[str]) -> str:
    if args.command == "train":
        from .training.cli import how_to_go_on

        return how_to_go_on(args, "mjfrontal", argv)
    if args.command == "sweep":
        return "the same command resumes its unfinished trials"
    return "its output was not written (every file is written whole or not at all)"


if __name__ == "__main__":
    sys.exit(main())
