"""Train the paper's Pose Regressor baseline (the Table I CNN regressing tilt and pan) on the train persons,
report its mean absolute error on the test persons, and run its controller through the paper's protocol.

    python training/train_pose_regressor.py --hpid ../shared/hpid --out runs/pose_hpid.safetensors
    python training/train_pose_regressor.py --dataset synthetic --out runs/pose_synthetic.safetensors
    python training/train_pose_regressor.py --hpid ../shared/hpid --crop detector --out runs/pose_detector.safetensors

With ``--crop detector`` the HPID's crops are taken at the face detector's boxes (train and test alike, the
``--fallback`` rule where it finds no face), as ``mjfrontal evaluate --crop detector`` scores an agent.
"""
import argparse
import json
import sys
from dataclasses import asdict, fields

import torch

from mjfrontal.agents.pose import PoseConfig, PoseControllerAgent, pose_errors, save_pose_net, train_pose_regressor
from mjfrontal.cli import count, non_negative, seed
from mjfrontal.data import load_faces
from mjfrontal.data.crops import CROPS, FALLBACKS
from mjfrontal.data.hpid import load_hpid
from mjfrontal.data.sources import DATASETS
from mjfrontal.envs.backends import BACKENDS
from mjfrontal.evaluation import as_dicts, evaluate, markdown_table


# argparse types of PoseConfig's fields where the CLI has one (a bad value is named with its flag)
FIELD_TYPES = {"epochs": count, "batch_size": count, "seed": seed, "weight_decay": non_negative,
               "brightness": non_negative}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", choices=DATASETS, default=None,
                        help="default: hpid when --hpid / $MJFRONTAL_HPID is set, else synthetic")
    parser.add_argument("--hpid", default=None)
    parser.add_argument("--crop", choices=CROPS, default="annotated",
                        help="the HPID's crops: at the annotated boxes (the paper's) or the face detector's")
    parser.add_argument("--fallback", choices=FALLBACKS, default="keep",
                        help="with --crop detector, where no face is found (default: keep the nearest box)")
    parser.add_argument("--out", default="runs/pose_regressor.safetensors")
    parser.add_argument("--backend", choices=BACKENDS, default="lookup",
                        help="backend of the protocol run (default lookup: the images the regressor was fit on)")
    parser.add_argument("--episodes", type=count, default=500)
    parser.add_argument("--threads", type=count, default=2, help="torch threads (the result depends on it: float "
                                                                   "sums are ordered by the thread count)")
    for f in fields(PoseConfig):  # PoseConfig checks every value's range too
        flag = f"--{f.name.replace('_', '-')}"
        if isinstance(f.default, bool):
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default)
        else:
            parser.add_argument(flag, type=FIELD_TYPES.get(f.name, type(f.default)), default=f.default)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        cfg = PoseConfig(**{f.name: getattr(args, f.name) for f in fields(PoseConfig)})
        if args.crop == "annotated":
            faces = load_faces(hpid=args.hpid, dataset=args.dataset)
        elif args.dataset not in (None, "hpid"):
            raise ValueError(f"--crop detector crops the HPID's frames; not --dataset {args.dataset}")
        else:
            faces = load_hpid(args.hpid, crop="detector", fallback=args.fallback)
    except (ValueError, FileNotFoundError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    splits = faces.splits()
    net = train_pose_regressor(faces, splits["train"], cfg)
    tilt, pan = pose_errors(net, faces, splits["test"])
    print(f"pose regressor on the test persons ({faces.source}): mean abs tilt {tilt:.2f}°, pan {pan:.2f}° "
          "(paper, HPID: 16.67°, 13.71°)")
    save_pose_net(net, args.out, data=faces.source, config=json.dumps(asdict(cfg)))
    results = evaluate(PoseControllerAgent(net), faces=faces, backend=args.backend, episodes=args.episodes)
    print(markdown_table(results))
    with open(args.out.removesuffix(".safetensors") + ".json", "w") as f:
        json.dump({"data": faces.source, "config": asdict(cfg), "test_abs_tilt": tilt, "test_abs_pan": pan,
                   "protocol": as_dicts(results)}, f, indent=2)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
