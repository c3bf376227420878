"""The paper's evaluation protocol (Table II): 500 greedy episodes of 20 actions per split.

Starts come from ``numpy.random.RandomState(seed)``, drawn per episode in the authors' order: the series
(uniform over the split), then the tilt index, then the pan index. The score is the mean episode reward and
the mean absolute tilt and pan error after the last action.

``every_start=True`` runs the every-start protocol instead: one episode from every grid start of every series
of the split (series x 7 tilts x 13 pans, no sampling), so no draw of starts favours an agent. Both protocols
also report the signed mean final error (the bias: an agent that stops one tilt cell short shows it there) and
the same numbers per person.

The same protocol scores the continuous env (the same grid starts, ``continuous=True``) and a moving head
(``head_motion=...``), and two measures of how steady the shot is near frontal (the paper names the
agent's oscillations there as a weakness), counted per episode over both axes while the error is within
``NEAR`` degrees: ``sign_changes`` of the error (overshooting the target) and ``reversals`` of its change
(back-and-forth moves, which also catch a discrete agent hopping between frontal and one step off), both
ignoring anything under ``TOL`` degrees.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from tqdm.auto import tqdm

from ..data import PANS, TILTS
from ..data.grid import person_of
from ..envs.continuous import FrontalShotContinuousEnv
from ..envs.frontal_shot import FrontalShotEnv

NEAR = 15.0  # degrees: one grid step of pan
TOL = 0.5  # degrees: smaller errors and moves count as none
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
    sign_changes: float = float("nan")
    reversals: float = float("nan")
    mean_signed_tilt: float = float("nan")
    mean_signed_pan: float = float("nan")
    protocol: str = "paper"  # or "every-start"
    persons: tuple = ()  # PersonResult of each person of the split


@dataclass(frozen=True)
class PersonResult:
    person: int  # 1-based
    episodes: int
    mean_reward: float
    mean_abs_tilt: float
    mean_abs_pan: float
    mean_signed_tilt: float
    mean_signed_pan: float


def protocol_starts(series_pool: tuple[int, ...], episodes: int, seed: int) -> list[tuple[int, int, int]]:
    """(series, tilt index, pan index) of each episode, drawn as the authors' env drew them."""
    rs = np.random.RandomState(seed)
    return [(series_pool[rs.randint(0, len(series_pool))], rs.randint(0, len(TILTS)), rs.randint(0, len(PANS)))
            for _ in range(episodes)]


def start_options(series_pool: tuple[int, ...], episodes: int, seed: int) -> list[dict]:
    """The protocol's starts as ``reset`` options (degrees)."""
    return [{"series": s, "tilt": TILTS[ti], "pan": PANS[pi]}
            for s, ti, pi in protocol_starts(series_pool, episodes, seed)]


def every_start_options(series_pool: tuple[int, ...]) -> list[dict]:
    """Every grid start of every series of the pool, as ``reset`` options: series-major, then tilt, then pan."""
    return [{"series": s, "tilt": t, "pan": p} for s in series_pool for t in TILTS for p in PANS]


def run_episodes(agent, env, starts: list[dict], progress: bool = True, desc: str = "",
                 seed: int = PAPER_SEED) -> tuple[np.ndarray, np.ndarray]:
    """Greedy episodes from the given reset options: the signed (tilt, pan) error against the env's target
    at each step, start included, (episodes, steps + 1, 2), and each episode's total reward. The env is
    seeded at the first reset, so what the starts leave to chance (a moving head's turns) repeats too."""
    target = np.asarray(env.target)
    errors, rewards = [], []
    for i, options in enumerate(tqdm(starts, desc=desc or agent.name, unit="ep", disable=not progress,
                                     leave=False)):
        obs, info = env.reset(seed=seed if i == 0 else None, options=options)
        poses, total, truncated = [(info["tilt"], info["pan"])], 0.0, False
        while not truncated:
            obs, reward, _, truncated, info = env.step(agent.act(obs, info))
            total += reward
            poses.append((info["tilt"], info["pan"]))
        errors.append(np.asarray(poses) - target)
        rewards.append(total)
    return np.asarray(errors), np.asarray(rewards)


def steadiness(errors: np.ndarray, near: float = NEAR, tol: float = TOL) -> tuple[float, float]:
    """(sign changes, reversals) per episode near the target, summed over tilt and pan (see the module doc).
    Errors and moves within ``tol`` degrees count as zero, so a hovering drone's millimetre jitter is no
    oscillation."""
    e = np.where(np.abs(errors) > tol, errors, 0.0)
    both_near = (np.abs(errors[:, 1:]) <= near) & (np.abs(errors[:, :-1]) <= near)
    sign_changes = (e[:, 1:] * e[:, :-1] < 0) & both_near
    delta = np.diff(errors, axis=1)
    delta = np.where(np.abs(delta) > tol, delta, 0.0)
    reversals = (delta[:, 1:] * delta[:, :-1] < 0) & both_near[:, 1:] & both_near[:, :-1]
    return float(sign_changes.sum(axis=(1, 2)).mean()), float(reversals.sum(axis=(1, 2)).mean())


def per_person(starts: list[dict], errors: np.ndarray, rewards: np.ndarray) -> tuple[PersonResult, ...]:
    """The episodes' final errors and rewards grouped by the person of their start's series."""
    persons = np.array([person_of(o["series"]) for o in starts])
    rows = []
    for person in sorted(set(persons.tolist())):
        mine = persons == person
        final = errors[mine, -1]
        rows.append(PersonResult(person, int(mine.sum()), float(rewards[mine].mean()),
                                 *(float(v) for v in np.abs(final).mean(axis=0)),
                                 *(float(v) for v in final.mean(axis=0))))
    return tuple(rows)


def evaluate_split(agent, env, split: str, episodes: int = PAPER_EPISODES,
                   seed: int = PAPER_SEED, progress: bool = True, every_start: bool = False) -> SplitResult:
    """Run the protocol on the env's series pool; the env's ``max_episode_steps`` sets the episode length.
    ``every_start``: the every-start protocol (``episodes`` is then the number of grid starts)."""
    starts = every_start_options(env.series_pool) if every_start else start_options(env.series_pool, episodes, seed)
    errors, rewards = run_episodes(agent, env, starts, progress, f"{agent.name} {split}", seed)
    final_err, start_err = np.abs(errors[:, -1]).mean(axis=0), np.abs(errors[:, 0]).mean(axis=0)
    signed = errors[:, -1].mean(axis=0)
    return SplitResult(agent.name, split, len(starts), float(np.mean(rewards)), float(final_err[0]),
                       float(final_err[1]), float(start_err[0]), float(start_err[1]), *steadiness(errors),
                       float(signed[0]), float(signed[1]), "every-start" if every_start else "paper",
                       per_person(starts, errors, rewards))


def evaluate(agent, splits: tuple[str, ...] = ("train", "test"), episodes: int = PAPER_EPISODES,
             seed: int = PAPER_SEED, steps: int = PAPER_STEPS, progress: bool = True, continuous: bool = False,
             every_start: bool = False, **env_kwargs) -> list[SplitResult]:
    """The protocol on each split, in a fresh env per split (``env_kwargs`` go to :class:`FrontalShotEnv`, or
    with ``continuous`` to :class:`FrontalShotContinuousEnv`); ``every_start``: the every-start protocol."""
    env_class = FrontalShotContinuousEnv if continuous else FrontalShotEnv
    results = []
    for split in splits:
        env = env_class(split=split, max_episode_steps=steps, **env_kwargs)
        try:
            results.append(evaluate_split(agent, env, split, episodes, seed, progress, every_start))
        finally:
            env.close()
    return results


def markdown_table(results: list[SplitResult]) -> str:
    rows = ["| agent | split | mean reward | mean abs tilt (°) | mean abs pan (°) | sign changes | reversals |",
            "|---|---|---:|---:|---:|---:|---:|"]
    rows += [f"| {r.agent} | {r.split} | {r.mean_reward:.2f} | {r.mean_abs_tilt:.2f} | {r.mean_abs_pan:.2f} | "
             f"{r.sign_changes:.2f} | {r.reversals:.2f} |" for r in results]
    return "\n".join(rows)


def bias_table(results: list[SplitResult]) -> str:
    """The signed final error (the bias) of each result, and of each of its persons."""
    rows = ["| agent | split | person | episodes | mean abs tilt (°) | mean abs pan (°) | signed tilt (°) | "
            "signed pan (°) |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in results:
        rows.append(f"| {r.agent} | {r.split} | all | {r.episodes} | {r.mean_abs_tilt:.2f} | {r.mean_abs_pan:.2f} | "
                    f"{r.mean_signed_tilt:+.2f} | {r.mean_signed_pan:+.2f} |")
        rows += [f"| | | {p.person} | {p.episodes} | {p.mean_abs_tilt:.2f} | {p.mean_abs_pan:.2f} | "
                 f"{p.mean_signed_tilt:+.2f} | {p.mean_signed_pan:+.2f} |" for p in r.persons]
    return "\n".join(rows)


def as_dicts(results: list[SplitResult]) -> list[dict]:
    return [asdict(r) for r in results]
