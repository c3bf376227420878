"""The paper's evaluation protocol (Table II): 500 greedy episodes of 20 actions per split.

Starts come from ``numpy.random.RandomState(seed)``, drawn per episode in the authors' order: the series
(uniform over the split), then the tilt index, then the pan index. The score is the mean episode reward and
the mean absolute tilt and pan error after the last action.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from tqdm.auto import tqdm

from ..data import PANS, TILTS
from ..envs.frontal_shot import FrontalShotEnv

PAPER_SEED = 12345
PAPER_EPISODES = 500
PAPER_STEPS = 20


@dataclass(frozen=True)
class SplitResult:
    agent: str
    split: str
    episodes: int
    mean_reward: float
    mean_abs_tilt: float
    mean_abs_pan: float
    start_abs_tilt: float
    start_abs_pan: float


def protocol_starts(series_pool: tuple[int, ...], episodes: int, seed: int) -> list[tuple[int, int, int]]:
    """(series, tilt index, pan index) of each episode, drawn as the authors' env drew them."""
    rs = np.random.RandomState(seed)
    return [(series_pool[rs.randint(0, len(series_pool))], rs.randint(0, len(TILTS)), rs.randint(0, len(PANS)))
            for _ in range(episodes)]


def start_options(series_pool: tuple[int, ...], episodes: int, seed: int) -> list[dict]:
    """The protocol's starts as ``reset`` options (degrees)."""
    return [{"series": s, "tilt": TILTS[ti], "pan": PANS[pi]} for s, ti, pi in protocol_starts(series_pool, episodes, seed)]


def evaluate_split(agent, env: FrontalShotEnv, split: str, episodes: int = PAPER_EPISODES,
                   seed: int = PAPER_SEED, progress: bool = True) -> SplitResult:
    """Run the protocol on the env's series pool; the env's ``max_episode_steps`` sets the episode length."""
    rewards, final, start = [], [], []
    target = np.asarray(env.target)
    for options in tqdm(start_options(env.series_pool, episodes, seed), desc=f"{agent.name} {split}", unit="ep",
                        disable=not progress, leave=False):
        obs, info = env.reset(options=options)
        start.append((info["tilt"], info["pan"]))
        total, truncated = 0.0, False
        while not truncated:
            obs, reward, _, truncated, info = env.step(agent.act(obs, info))
            total += reward
        rewards.append(total)
        final.append((info["tilt"], info["pan"]))
    final_err = np.abs(np.asarray(final) - target).mean(axis=0)
    start_err = np.abs(np.asarray(start) - target).mean(axis=0)
    return SplitResult(agent.name, split, episodes, float(np.mean(rewards)), float(final_err[0]),
                       float(final_err[1]), float(start_err[0]), float(start_err[1]))


def evaluate(agent, splits: tuple[str, ...] = ("train", "test"), episodes: int = PAPER_EPISODES,
             seed: int = PAPER_SEED, steps: int = PAPER_STEPS, progress: bool = True,
             **env_kwargs) -> list[SplitResult]:
    """The protocol on each split, in a fresh env per split (``env_kwargs`` go to :class:`FrontalShotEnv`)."""
    results = []
    for split in splits:
        env = FrontalShotEnv(split=split, max_episode_steps=steps, **env_kwargs)
        try:
            results.append(evaluate_split(agent, env, split, episodes, seed, progress))
        finally:
            env.close()
    return results


def markdown_table(results: list[SplitResult]) -> str:
    rows = ["| agent | split | mean reward | mean abs tilt (°) | mean abs pan (°) |",
            "|---|---|---:|---:|---:|"]
    rows += [f"| {r.agent} | {r.split} | {r.mean_reward:.2f} | {r.mean_abs_tilt:.2f} | {r.mean_abs_pan:.2f} |"
             for r in results]
    return "\n".join(rows)


def as_dicts(results: list[SplitResult]) -> list[dict]:
    return [asdict(r) for r in results]
