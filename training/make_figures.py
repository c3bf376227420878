"""The paper's figures for a DQN run: learning curves (Fig. 2) and control sequences on train and test persons
(Figs. 3 and 4), as PNGs in the run folder.

    python training/make_figures.py runs/dqn-default-hpid --hpid ../shared/hpid
"""
import argparse
from pathlib import Path

from mjfrontal.agents import make_agent
from mjfrontal.data import load_faces
from mjfrontal.data.sources import DATASETS
from mjfrontal.envs import FrontalShotEnv
from mjfrontal.envs.backends import BACKENDS
from mjfrontal.evaluation.figures import control_sequences, learning_curves
from mjfrontal.evaluation.protocol import start_options


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", help="the run folder (holds log.csv and best.safetensors)")
    parser.add_argument("--agent", default=None, help="agent for the control sequences (default: the run's best)")
    parser.add_argument("--dataset", choices=DATASETS, default=None)
    parser.add_argument("--hpid", default=None)
    parser.add_argument("--backend", choices=BACKENDS, default="mujoco")
    parser.add_argument("--rows", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    run = Path(args.run)
    print("wrote", learning_curves(run / "log.csv", run / "learning_curves.png"))
    agent = make_agent(args.agent or str(run / "best.safetensors"))
    faces = load_faces(hpid=args.hpid, dataset=args.dataset)
    for split, name in (("train", "control_train.png"), ("test", "control_test.png")):
        env = FrontalShotEnv(faces=faces, split=split, backend=args.backend)
        starts = start_options(env.series_pool, args.rows, args.seed)
        print("wrote", control_sequences(agent, env, starts, run / name))
        env.close()


if __name__ == "__main__":
    main()
