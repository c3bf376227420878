"""Train the paper's pose regressor baseline (the Table I CNN regressing tilt and pan) on the train persons,
report its mean absolute error on the test persons and fly its controller through the paper's protocol: the
recipe ``pose`` (``--recipe pose-synthetic`` on the built-in heads, ``pose-detector`` at the face detector's
boxes); ``mjfrontal train --recipe pose`` is the same.

    python training/train_pose_regressor.py --hpid ../shared/hpid --out runs/pose_hpid.safetensors
"""
import sys

from mjfrontal.training.cli import main

if __name__ == "__main__":
    sys.exit(main(prog="train_pose_regressor.py", default_recipe="pose"))
