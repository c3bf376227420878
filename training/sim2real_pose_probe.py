"""Sim-to-real probe: train the pose regressor on procedural heads only, score it on the real HPID.

No real pixel goes into training: the regressor fits the procedural heads of the given export seeds (15
persons each) less the last two persons, who are the held-out procedural check; the real persons 1-10 are
only scored. The real persons 11-15 are the exam: they are scored only with --reveal-test, once per shipped
model after its recipe is fixed (docs/sim2real-recipe.md). Prints one JSON row (also appended to --log): the
capture, the randomisation, the held-out procedural error and the real persons 1-10 mean abs errors, plus the
slope and offset of the predictions against the true pose on them (a regressor that transferred has slope 1,
offset 0).

    python training/sim2real_pose_probe.py --hpid ../shared/hpid --seeds 0 1 2 --sessions 2 --epochs 12
"""
import argparse
import json
import sys
import time

import numpy as np
import torch

from mjfrontal.agents.pose import PoseConfig, pose_errors, predict, save_pose_net, train_pose_regressor
from mjfrontal.cli import count
from mjfrontal.data import FaceSet, load_hpid
from mjfrontal.data.kornia_sessions import kornia_sessions
from mjfrontal.data.synthetic.capture import Capture
from mjfrontal.data.synthetic.dataset import load_synthetic


def grid_samples(faces: FaceSet, series: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    from mjfrontal.data import PANS, TILTS

    images = np.asarray(faces.grid[list(series)]).reshape(-1, 64, 64, 3)
    poses = np.tile(np.array([(t, p) for t in TILTS for p in PANS], np.float32), (len(series), 1))
    return images, poses


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hpid", required=True, help="the real HPID, scored only")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="procedural export seeds, 15 persons each")
    parser.add_argument("--tilt-gain", type=float, default=1.0)
    parser.add_argument("--tilt-curve", type=float, nargs=3, default=(), metavar=("T15", "T30", "T60"),
                        help="the head's tilt at labels 15, 30 and 60, in place of --tilt-gain")
    parser.add_argument("--pan-gain", type=float, default=1.0)
    parser.add_argument("--box-scale", type=float, default=1.0)
    parser.add_argument("--studio-randomize", action="store_true", help="randomised lamps and wall per series")
    parser.add_argument("--brow-gain", type=float, default=1.0)
    parser.add_argument("--nose-gain", type=float, default=1.0)
    parser.add_argument("--box-shift", type=float, default=0.0, help="box centre shift, face widths x -sin(pan)")
    parser.add_argument("--box-raise", type=float, default=0.0, help="box centre raised by this many box heights")
    parser.add_argument("--head-pitch", type=float, default=0.0,
                        help="degrees the head at rest is seen from below (Capture.head_pitch)")
    parser.add_argument("--pitch-frame", choices=("world", "head"), default="world",
                        help="the pitch lowers the camera (world) or turns the head chin up (head)")
    parser.add_argument("--texture", type=float, nargs="?", const=1.0, default=0.0,
                        help="procedural skin and hair textures of this strength in [0, 1] (bare flag: 1)")
    parser.add_argument("--sessions", type=int, default=0, help="kornia-randomised copies of each train series")
    parser.add_argument("--strength", type=float, default=1.0, help="of the kornia randomisation")
    parser.add_argument("--epochs", type=count, default=40)
    parser.add_argument("--seed", type=int, default=0, help="the regressor's training seed (PoseConfig.seed)")
    parser.add_argument("--workers", type=count, default=2, help="render processes for a new export")
    parser.add_argument("--tag", default="")
    parser.add_argument("--log", default=None, help="append the JSON row to this file")
    parser.add_argument("--out", default=None, help="save the regressor here (safetensors)")
    parser.add_argument("--reveal-test", action="store_true",
                        help="also score the real persons 11-15, the exam: once per shipped model, after its "
                             "recipe is fixed")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    capture = Capture(tilt_gain=args.tilt_gain, pan_gain=args.pan_gain, box_scale=args.box_scale,
                      random_studio=args.studio_randomize, brow_gain=args.brow_gain, nose_gain=args.nose_gain,
                      box_shift=args.box_shift, box_raise=args.box_raise, texture=args.texture,
                      tilt_curve=tuple(args.tilt_curve), head_pitch=args.head_pitch,
                      pitch_frame=args.pitch_frame)
    started = time.perf_counter()
    sets = [load_synthetic(seed=s, capture=capture, workers=args.workers) for s in args.seeds]
    crops = np.concatenate([np.asarray(s.crops) for s in sets])
    synthetic = FaceSet(crops=crops, views=crops, source=" + ".join(s.source for s in sets))
    held_out = tuple(range(synthetic.n_series - 4, synthetic.n_series))
    train = tuple(range(synthetic.n_series - 4))
    if args.sessions:
        fit = kornia_sessions(synthetic, train, args.sessions, args.strength)
        fit_series = tuple(range(fit.n_series))
    else:
        fit, fit_series = synthetic, train
    prepared = time.perf_counter()
    net = train_pose_regressor(fit, fit_series, PoseConfig(epochs=args.epochs, seed=args.seed))
    trained = time.perf_counter()
    real = load_hpid(args.hpid)
    images, poses = grid_samples(real, tuple(range(20)))
    fitted = [np.polyfit(poses[:, i], predict(net, images)[:, i], 1) for i in range(2)]
    row = {"tag": args.tag, "capture": vars(capture), "seeds": args.seeds, "sessions": args.sessions,
           "strength": args.strength, "epochs": args.epochs, "seed": args.seed, "prepare_s": round(prepared - started),
           "train_s": round(trained - prepared),
           "held_out_procedural": [round(v, 2) for v in pose_errors(net, synthetic, held_out)],
           "real_persons_1_10": [round(v, 2) for v in pose_errors(net, real, tuple(range(20)))],
           "slope_offset_tilt_pan": [[round(float(v), 3) for v in f] for f in fitted]}
    if args.reveal_test:
        row["real_persons_11_15"] = [round(v, 2) for v in pose_errors(net, real, tuple(range(20, 30)))]
    print(json.dumps(row))
    if args.log:
        with open(args.log, "a") as f:
            f.write(json.dumps(row) + "\n")
    if args.out:
        save_pose_net(net, args.out, data=synthetic.source)
    return 0


if __name__ == "__main__":
    sys.exit(main())
