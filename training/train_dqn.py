"""Train the paper's DQN agent: ``python training/train_dqn.py --preset paper|default|smoke --hpid PATH``.

A thin wrapper over :mod:`mjfrontal.training.cli` (the ``mjfrontal train`` command uses the same parser).
"""
import sys

from mjfrontal.training.cli import build_parser, main

__all__ = ["build_parser", "main"]

if __name__ == "__main__":
    sys.exit(main(prog="train_dqn.py"))
