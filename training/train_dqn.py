"""The main job: ``MUJOCO_GL=egl python training/train_dqn.py`` trains the recipe ``sim2real``: three
members, each a pose trunk, then the paper's DQN, on the built-in sim-to-real set alone, and one agent greedy on
their mean Q-value, flown as its mirror average. ``--recipe paper|default|...`` picks another;
``mjfrontal train`` is the same command (:mod:`mjfrontal.training.cli`)."""
import sys

from mjfrontal.training.cli import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main(prog="train_dqn.py"))
