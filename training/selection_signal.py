"""Does the procedural selection score predict the real faces? The rank correlation over runs' checkpoints.

For each run folder of the sim-to-real main job (trained with ``--hpid``, so that ``real_hpid.csv`` holds the
real persons 1-10 at every checkpoint): every checkpoint's reward on the selecting split (the held-out
procedural persons, ``table3.csv``; the checkpoints' average from ``average.csv``) beside its reward on the
real persons 1-10 (``real_hpid.csv``, ``real_hpid_average.csv``), and Spearman's rank correlation between
the two over all the runs' checkpoints and within each run.

    python training/selection_signal.py runs/s2r-seed1 runs/s2r-seed2 runs/s2r-seed3
"""
import argparse
import csv
import sys
from pathlib import Path

from scipy.stats import spearmanr


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def checkpoints(run: Path, select: str = "test") -> list[tuple[str, float, float]]:
    """(checkpoint, selection reward, real persons 1-10 reward) of each trained checkpoint, then the average."""
    real = {int(r["step"]): r["train_reward"] for r in _rows(run / "real_hpid.csv")}
    out = [(f"{int(r['step']):,}", r[f"{select}_reward"], real[int(r["step"])])
           for r in _rows(run / "table3.csv") if r["step"] > 0]
    if (run / "average.csv").is_file():
        out.append(("average", _rows(run / "average.csv")[0][f"{select}_reward"],
                    _rows(run / "real_hpid_average.csv")[0]["train_reward"]))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="run folders trained with --hpid")
    args = parser.parse_args(argv)
    pooled = []
    print("| run | checkpoint | held-out procedural reward (selects) | real persons 1-10 reward |")
    print("|---|---|---:|---:|")
    for run in args.runs:
        rows = checkpoints(run)
        pooled += rows
        for name, sel, real in rows:
            print(f"| {run.name} | {name} | {sel:.2f} | {real:.2f} |")
    print()
    for run in args.runs:
        rows = checkpoints(run)
        rho = spearmanr([r[1] for r in rows], [r[2] for r in rows]).statistic
        print(f"{run.name}: Spearman {rho:+.2f} over {len(rows)} checkpoints")
    rho = spearmanr([r[1] for r in pooled], [r[2] for r in pooled]).statistic
    print(f"all runs: Spearman {rho:+.2f} over {len(pooled)} checkpoints")
    return 0


if __name__ == "__main__":
    sys.exit(main())
