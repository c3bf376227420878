"""Train a continuous-control agent (PPO) on ``FrontalShotContinuousEnv``: commanded tilt/pan rates.

    MUJOCO_GL=egl python training/train_continuous.py                          # procedural heads, live 3D
    MUJOCO_GL=egl python training/train_continuous.py --hpid ../shared/hpid    # HPID billboard

Evaluates with the paper's protocol (the same grid starts as the discrete agents) every --eval-every steps
and keeps the best checkpoint on the train split; ``mjfrontal evaluate --agent RUN/best.safetensors`` and
``mjfrontal video --agent ...`` run it.
"""
import argparse
import sys

from mjfrontal.cli import count, non_negative, seed
from mjfrontal.data import load_faces
from mjfrontal.data.sources import DATASETS
from mjfrontal.envs.backends import BACKENDS
from mjfrontal.training.ppo import PPO_PRESETS, train_ppo


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", choices=sorted(PPO_PRESETS), default="default")
    parser.add_argument("--total-steps", type=count, metavar="N")
    parser.add_argument("--eval-every", type=count, metavar="N")
    parser.add_argument("--eval-episodes", type=count, metavar="N")
    parser.add_argument("--backend", choices=BACKENDS)
    parser.add_argument("--head-motion", choices=("turn", "random_walk"), help="train on a moving subject")
    parser.add_argument("--head-speed", type=non_negative, metavar="DEG", help="degrees per step of the head's motion")
    parser.add_argument("--randomize", type=float, metavar="STRENGTH",
                        help="domain randomisation of the live heads' render in training, a strength in [0, 1] "
                             "(lamps, head colours, wall, camera, blur, noise, JPEG; drawn per episode); default 0")
    parser.add_argument("--init-from", metavar="PATH.safetensors",
                        help="start the trunk from a Table I network we trained (e.g. the shipped DQN)")
    parser.add_argument("--seed", type=seed)
    parser.add_argument("--dataset", choices=DATASETS)
    parser.add_argument("--hpid", metavar="PATH", help="the HPID folder; default $MJFRONTAL_HPID")
    parser.add_argument("--cache-dir", metavar="PATH")
    parser.add_argument("--out", metavar="DIR", default="runs/ppo-default")
    parser.add_argument("--no-progress", dest="progress", action="store_false")
    args = parser.parse_args(argv)
    overrides = {k: v for k, v in {"total_steps": args.total_steps, "eval_every": args.eval_every,
                                   "eval_episodes": args.eval_episodes, "backend": args.backend,
                                   "head_motion": args.head_motion, "head_speed": args.head_speed,
                                   "look_strength": args.randomize, "init_from": args.init_from,
                                   "seed": args.seed}.items() if v is not None}
    try:
        config = PPO_PRESETS[args.preset].replace(**overrides)
        faces = load_faces(hpid=args.hpid, dataset=args.dataset, cache_dir=args.cache_dir, progress=args.progress)
        summary = train_ppo(config, faces, args.out, progress=args.progress)
    except (ValueError, FileNotFoundError, FileExistsError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    print(f"trained {summary['steps']:,} steps in {summary['seconds'] / 60:.1f} min "
          f"({summary['steps_per_s']:.0f} steps/s); best on the train split: step {summary['best']['step']:,} "
          f"-> {summary['best']['path']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
