"""Tracking a moving subject: the error over time while the head turns, for discrete and continuous agents.

Episodes start at the protocol's grid starts (so the agent first finds the face's front, then has to hold it
while the head keeps turning). The curves are the mean absolute tilt and pan error relative to the turned
head at each step; the steady-state figure is their mean over the last ``tail`` steps.
"""
from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backend_bases import FigureCanvasBase  # noqa: E402

from ..envs.continuous import FrontalShotContinuousEnv  # noqa: E402
from ..envs.frontal_shot import FrontalShotEnv  # noqa: E402
from ..files import atomic_write  # noqa: E402
from .protocol import PAPER_SEED, run_episodes, start_options  # noqa: E402

# the figure formats matplotlib writes (png, pdf, svg, ...), as ".png": what --out may end in
FIGURE_SUFFIXES = tuple(sorted("." + ext for ext in FigureCanvasBase.get_supported_filetypes()))


@dataclass(frozen=True)
class Tracking:
    agent: str
    head_motion: str
    head_speed: float
    tilt: np.ndarray  # (steps + 1,) mean |tilt error| at each step, the start included
    pan: np.ndarray
    tail: int

    @property
    def steady_tilt(self) -> float:
        return float(self.tilt[-self.tail:].mean())

    @property
    def steady_pan(self) -> float:
        return float(self.pan[-self.tail:].mean())


def track(agent, head_motion: str, head_speed: float, *, split: str = "test", episodes: int = 100,
          steps: int = 40, seed: int = PAPER_SEED, tail: int = 10, progress: bool = False, **env_kwargs) -> Tracking:
    """Run ``agent`` (its env from ``agent.continuous``) against a head moving ``head_speed`` deg per step."""
    env_class = FrontalShotContinuousEnv if getattr(agent, "continuous", False) else FrontalShotEnv
    env = env_class(split=split, max_episode_steps=steps, head_motion=head_motion, head_speed=head_speed,
                    **env_kwargs)
    try:
        errors, _ = run_episodes(agent, env, start_options(env.series_pool, episodes, seed), progress,
                                 f"{agent.name} {head_motion} {head_speed:g}", seed)
    finally:
        env.close()
    mean = np.abs(errors).mean(axis=0)
    return Tracking(agent.name, head_motion, float(head_speed), mean[:, 0], mean[:, 1], min(tail, steps))


def plot_tracking(results: list[Tracking], out_png: str | os.PathLike, title: str = "") -> Path:
    """Tilt and pan error against the step, one line per (agent, head speed)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for r in results:
        label = f"{r.agent}, {r.head_motion} {r.head_speed:g}°/step"
        for ax, curve in zip(axes, (r.tilt, r.pan), strict=True):
            ax.plot(np.arange(len(curve)), curve, lw=1.6, label=label)
    for ax, name in zip(axes, ("tilt", "pan"), strict=True):
        ax.set_xlabel("step")
        ax.set_ylabel(f"mean |{name} error| (°)")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7, loc="upper right")
    fig.suptitle(title or "tracking a moving head")
    fig.tight_layout()
    out = Path(out_png)
    with atomic_write(out) as tmp:
        fig.savefig(tmp, format=out.suffix[1:].lower(), dpi=110)
    plt.close(fig)
    return out


def write_tracking_csv(results: list[Tracking], out_csv: str | os.PathLike) -> Path:
    """One row per (agent, motion, speed, step): the mean absolute tilt and pan error."""
    out = Path(out_csv)
    with atomic_write(out) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["agent", "head_motion", "head_speed", "step", "abs_tilt", "abs_pan"])
        for r in results:
            writer.writerows([r.agent, r.head_motion, r.head_speed, k, f"{t:.4f}", f"{p:.4f}"]
                             for k, (t, p) in enumerate(zip(r.tilt, r.pan, strict=True)))
    return out
