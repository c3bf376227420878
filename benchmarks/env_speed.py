"""Env steps per second on one core, in one run: the lookup backend, the flown + rendered discrete env, the
continuous env, and the authors' simulator restated as a minimal dict-lookup replay env.

    python benchmarks/env_speed.py --hpid ../shared/hpid [--steps 3000]
"""
import argparse
import os
import time

import numpy as np
import torch

from mjfrontal.data import load_faces
from mjfrontal.envs import FrontalShotContinuousEnv, FrontalShotEnv
from mjfrontal.evaluation.reference_replay import ReplayEnv


def rate(step, actions) -> float:
    t = time.perf_counter()
    for a in actions:
        step(a)
    return len(actions) / (time.perf_counter() - t)


def env_rate(env, actions) -> float:
    env.reset(seed=0)

    def step(a):
        if env.step(a)[3]:
            env.reset()
    try:
        return rate(step, actions)
    finally:
        env.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hpid", default=None, help="the HPID folder (default $MJFRONTAL_HPID)")
    parser.add_argument("--steps", type=int, default=3000, help="steps per env (the lookup ones run 10x more)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core, as "per core" says
    faces = load_faces(hpid=args.hpid, progress=False)
    rng = np.random.default_rng(0)
    discrete = rng.integers(0, 5, 10 * args.steps).tolist()
    continuous = list(rng.uniform(-1, 1, (args.steps, 2)).astype(np.float32))

    replay = ReplayEnv(faces, 0, 20, seed=0)
    replay.reset()
    rows = {"minimal replay (authors' simulator)": rate(replay.step, discrete),
            "discrete, lookup backend": env_rate(FrontalShotEnv(faces=faces, backend="lookup"), discrete),
            "discrete, flown + rendered (mujoco)": env_rate(FrontalShotEnv(faces=faces, backend="mujoco"),
                                                            discrete[:args.steps]),
            "continuous, flown + rendered (mujoco)": env_rate(FrontalShotContinuousEnv(faces=faces, backend="mujoco"),
                                                              continuous)}
    base = rows["minimal replay (authors' simulator)"]
    print(f"{'env':40s} {'steps/s/core':>13s} {'vs replay':>10s}")
    for name, r in rows.items():
        print(f"{name:40s} {r:13,.0f} {r / base:9.2f}x")


if __name__ == "__main__":
    main()
