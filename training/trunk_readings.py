"""What pose trunks read on the real persons 1-10: the mean predicted tilt of every pan at one tilt label (a
bias that depends on the pan shows here), and the mean abs error over every grid image. Persons 11-15, the
exam, are not read.

    python training/trunk_readings.py --hpid ../shared/hpid models/sim2real-pose.safetensors runs/x/trunk.safetensors
"""
import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from mjfrontal.agents.pose import load_pose_net, pose_errors, predict
from mjfrontal.data import PANS, TILTS, load_hpid
from mjfrontal.data.crops import CROPS
from mjfrontal.data.grid import SERIES_PER_PERSON

DEVELOPMENT = tuple(range(10 * SERIES_PER_PERSON))  # persons 1-10


def readings(net, faces, tilt: int) -> np.ndarray:
    """(len(PANS),): the mean predicted tilt of the persons 1-10 images at label (tilt, pan), per pan."""
    ti = TILTS.index(tilt)
    images = np.asarray(faces.grid[list(DEVELOPMENT), ti]).reshape(-1, 64, 64, 3)
    return predict(net, images)[:, 0].reshape(len(DEVELOPMENT), len(PANS)).mean(axis=0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("trunks", nargs="+", help="pose trunk .safetensors files")
    parser.add_argument("--hpid", required=True, help="the real HPID (persons 1-10 are read)")
    parser.add_argument("--tilt", type=int, default=0, choices=[t for t in TILTS if abs(t) < 90],
                        help="the tilt label whose readings are printed per pan (default 0)")
    parser.add_argument("--crop", choices=CROPS, default="annotated",
                        help="the real crops: at the annotated boxes, or at the face detector's")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    faces = load_hpid(args.hpid, crop=args.crop)
    print("| trunk (persons 1-10) | MAE tilt / pan | " + " | ".join(f"{p:+d}" for p in PANS) + " |")
    print("|---|---|" + "---:|" * len(PANS))
    for path in args.trunks:
        net = load_pose_net(path)
        tilt_err, pan_err = pose_errors(net, faces, DEVELOPMENT)
        row = readings(net, faces, args.tilt)
        print(f"| {Path(path)} | {tilt_err:.2f} / {pan_err:.2f} | " + " | ".join(f"{v:+.1f}" for v in row) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
