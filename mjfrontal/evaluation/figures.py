"""The paper's figures for a training run: learning curves (Fig. 2) and control sequences (Figs. 3 and 4)."""
from __future__ import annotations

import csv
import os
from pathlib import Path

import cv2
import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..envs.base import FrontalShotBase  # noqa: E402


def learning_curves(log_csv: str | os.PathLike, out_png: str | os.PathLike, window: int = 100) -> Path:
    """Episode reward and mean Q against training steps, raw and as a running mean over ``window`` episodes."""
    with open(log_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{log_csv}: no episodes logged yet")
    step = np.array([float(r["step"]) for r in rows])
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for ax, key, label in ((axes[0], "episode_reward", "episode reward"), (axes[1], "mean_q", "mean Q")):
        y = np.array([float(r[key]) for r in rows])
        ok = np.isfinite(y)
        ax.plot(step[ok], y[ok], lw=0.4, alpha=0.35, color="tab:blue")
        if ok.sum() >= window:
            smooth = np.convolve(y[ok], np.ones(window) / window, mode="valid")
            ax.plot(step[ok][window - 1:], smooth, lw=1.8, color="tab:blue", label=f"mean of {window} episodes")
            ax.legend(loc="lower right")
        ax.set_xlabel("training step")
        ax.xaxis.set_major_formatter(matplotlib.ticker.EngFormatter(sep=""))  # 200k, not 200000
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    fig.suptitle(f"D-RL learning curves ({Path(log_csv).parent.name})")
    fig.tight_layout()
    out = Path(out_png)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def control_sequences(agent, env: FrontalShotBase, starts: list[dict], out_png: str | os.PathLike,
                      steps: int = 10, cell: int = 96) -> Path:
    """One row per start: the drone-camera observations along the agent's greedy actions, labelled."""
    rows = []
    for options in starts:
        obs, info = env.reset(options=options)
        tiles = [_tile(obs, f"{info['tilt']:+.0f}/{info['pan']:+.0f}", "start", cell)]
        for _ in range(steps):
            obs, _, _, _, info = env.step(agent.act(obs, info))
            tiles.append(_tile(obs, f"{info['tilt']:+.0f}/{info['pan']:+.0f}", env.last_action, cell))
        rows.append(np.concatenate(tiles, axis=1))
    out = Path(out_png)
    cv2.imwrite(str(out), np.concatenate(rows, axis=0)[:, :, ::-1])
    return out


def _tile(obs: np.ndarray, pose: str, action: str, cell: int) -> np.ndarray:
    tile = np.full((cell + 30, cell, 3), 255, np.uint8)
    tile[:cell] = cv2.resize(obs, (cell, cell), interpolation=cv2.INTER_NEAREST)
    cv2.putText(tile, action, (3, cell + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(tile, pose, (3, cell + 26), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (90, 90, 90), 1, cv2.LINE_AA)
    tile[:, -1] = 255
    return tile
