"""Train a continuous-control agent (PPO, commanded tilt/pan rates): the recipe ``ppo`` on the live procedural
3D heads, or ``--recipe ppo-hpid --hpid ../shared/hpid`` on the HPID billboard (``mjfrontal train --recipe
ppo``). ``mjfrontal evaluate --agent RUN/best.safetensors`` and ``mjfrontal video --agent ...`` run it."""
import sys

from mjfrontal.training.cli import main

if __name__ == "__main__":
    sys.exit(main(prog="train_continuous.py", default_recipe="ppo"))
