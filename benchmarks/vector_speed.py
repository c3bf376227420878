"""Steps per second of the flown + rendered envs under SB3's SubprocVecEnv (spawn: one GL context per worker)
for 1, 2 and 4 workers on this machine, in one run.

    python benchmarks/vector_speed.py --hpid ../shared/hpid [--steps 2000]
"""
import argparse
import time
from functools import partial

import numpy as np
from stable_baselines3.common.vec_env import SubprocVecEnv


def make(env_id: str, hpid, cache_dir):
    def thunk():
        import gymnasium as gym

        import mjfrontal  # noqa: F401  (registers the ids in the worker)
        return gym.make(env_id, hpid=hpid, cache_dir=cache_dir, backend="mujoco")
    return thunk


def _uniform_actions(rng, n: int) -> np.ndarray:
    return rng.uniform(-1, 1, (n, 2)).astype(np.float32)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hpid", default=None, help="the HPID folder (default: $MJFRONTAL_HPID, else synthetic)")
    parser.add_argument("--cache-dir", default=None)
    parser.add_argument("--steps", type=int, default=2000, help="env steps in all, per measurement")
    args = parser.parse_args()
    print(f"{'env':32s} {'workers':>7s} {'steps/s':>9s} {'vs 1 worker':>12s}")
    for env_id in ("mjfrontal/FrontalShot-v1", "mjfrontal/FrontalShotContinuous-v1"):
        base = None
        for n in (1, 2, 4):
            venv = SubprocVecEnv([make(env_id, args.hpid, args.cache_dir)] * n, start_method="spawn")
            venv.seed(0)
            venv.reset()
            rng = np.random.default_rng(0)
            space = venv.action_space
            if hasattr(space, "n"):
                sample = partial(rng.integers, 0, space.n, n)
            else:
                sample = partial(_uniform_actions, rng, n)
            for _ in range(20):
                venv.step(sample())  # warm-up
            t = time.perf_counter()
            for _ in range(args.steps // n):
                venv.step(sample())
            rate = (args.steps // n) * n / (time.perf_counter() - t)
            venv.close()
            base = base or rate
            print(f"{env_id.split('/')[1]:32s} {n:7d} {rate:9,.0f} {rate / base:11.2f}x")


if __name__ == "__main__":
    main()
