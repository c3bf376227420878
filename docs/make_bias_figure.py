"""The final tilt and pan of every episode from every start on the real persons 1-10, before and after the
tilt-bias fix of rule 24-4 (docs/sim2real-recipe.md): ``docs/sim2real_bias.png``.

    python docs/make_bias_figure.py --hpid ../shared/hpid --before models/sim2real-dqn-v2.safetensors \\
        --after models/sim2real-dqn-v3.safetensors
"""
import argparse
from itertools import pairwise
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from mjfrontal.agents.qnet import load_qnet  # noqa: E402
from mjfrontal.data import PANS, TILTS, load_hpid  # noqa: E402
from mjfrontal.envs.frontal_shot import FrontalShotEnv  # noqa: E402
from mjfrontal.evaluation.protocol import every_start_options, run_episodes  # noqa: E402

HERE = Path(__file__).resolve().parent


def finals(path: str, faces) -> np.ndarray:
    """The signed final (tilt, pan) of every start of persons 1-10 (the train split)."""
    env = FrontalShotEnv(faces=faces, split="train", backend="lookup", max_episode_steps=20)
    try:
        errors, _ = run_episodes(load_qnet(path), env, every_start_options(env.series_pool), progress=True)
    finally:
        env.close()
    return errors[:, -1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hpid", required=True)
    parser.add_argument("--before", required=True, help="the agent before the fix")
    parser.add_argument("--after", required=True, help="the agent after it")
    parser.add_argument("--before-label", default="before (sim2real-dqn-v2, no pitch)")
    parser.add_argument("--after-label", default="after (sim2real-dqn-v3, rule 24-4)")
    parser.add_argument("--out", default=str(HERE / "sim2real_bias.png"))
    args = parser.parse_args()
    faces = load_hpid(args.hpid)
    runs = [(args.before_label, finals(args.before, faces), "tab:red"),
            (args.after_label, finals(args.after, faces), "tab:blue")]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8))
    for k, (ax, grid, name) in enumerate(zip(axes, (TILTS, PANS), ("tilt", "pan"), strict=True)):
        edges = np.array([grid[0] - 7.5] + [(a + b) / 2 for a, b in pairwise(grid)] + [grid[-1] + 7.5])
        for label, both, colour in runs:
            final = both[:, k]
            counts, _ = np.histogram(final, edges)
            ax.step(grid, 100 * counts / len(final), where="mid", color=colour,
                    label=f"{label}: signed {final.mean():+.1f}°, |{name}| {np.abs(final).mean():.1f}°")
        ax.set(xlabel=f"final {name} error (°)", ylabel="episodes (%)", xticks=grid[::2] if k else grid,
               title=f"final {name}, real persons 1-10, every start")
        ax.axvline(0, color="k", lw=0.8)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
