"""Train the DQN on the HPID cropped at the face detector's boxes: the recipe ``detector``
(``mjfrontal train --recipe detector``): ``python training/train_dqn_detector.py --hpid ../shared/hpid``.
Score it with ``mjfrontal evaluate --crop detector --backend lookup --agent DIR/best.safetensors``."""
import sys

from mjfrontal.training.cli import main

if __name__ == "__main__":
    sys.exit(main(prog="train_dqn_detector.py", default_recipe="detector"))
