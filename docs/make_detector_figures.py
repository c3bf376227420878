"""The face detector's figures (issue 16): detection rate per pose on the real HPID and on the procedural heads
(docs/detector_rate.png), its box against the HPID annotation per pose (docs/detector_box_error.png), and the
numbers per pose (docs/detector_hpid.csv).

``python docs/make_detector_figures.py --hpid ../shared/hpid [--cache-dir DIR]``

The detector runs once per frame and is cached (mjfrontal.data.detected), so a second run only draws. A face
counts as found when the detector returns a box; on the HPID, the box error is the offset of its centre from
the annotated centre (in annotated box widths / heights) and its size over the annotated size (the square
root of the area ratio), before the crop's BOX_SCALE.
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjfrontal.data.detected import hpid_detections  # noqa: E402
from mjfrontal.data.detector import BOX_SCALE  # noqa: E402
from mjfrontal.data.grid import PANS, POSES  # noqa: E402
from mjfrontal.data.sources import layout_folder  # noqa: E402
from mjfrontal.data.synthetic.dataset import load_synthetic  # noqa: E402

DOCS = Path(__file__).resolve().parent
TILTS_ALL = sorted({t for t, _ in POSES})
TRAIN_SERIES = 20  # persons 01-10, two series each


def per_pose(values: np.ndarray, reduce=np.nanmean) -> np.ndarray:
    """(n_series, 93) -> a (9 tilts, 13 pans) grid of ``reduce`` over the series, NaN where the HPID has no pose."""
    grid = np.full((len(TILTS_ALL), len(PANS)), np.nan)
    for i, (t, p) in enumerate(POSES):
        column = values[:, i]
        if np.isfinite(column).any():
            grid[TILTS_ALL.index(t), PANS.index(p)] = reduce(column)
    return grid


def box_error(det) -> dict[str, np.ndarray]:
    """Per frame: centre offset over the annotated width/height, size over the annotated size (NaN: no box)."""
    x, y, w, h = np.moveaxis(det.boxes, -1, 0)
    ax, ay, aw, ah = np.moveaxis(det.annotated.astype(float), -1, 0)
    return {"dx": (x + w / 2 - ax) / aw, "dy": (y + h / 2 - ay) / ah, "size": np.sqrt(w * h / (aw * ah))}


def heat(ax, grid, title, cmap, vmin, vmax, fmt):
    im = ax.imshow(grid, cmap=cmap, vmin=vmin, vmax=vmax, aspect="auto")
    ax.set_xticks(range(len(PANS)), [f"{p:+d}" for p in PANS], fontsize=7)
    ax.set_yticks(range(len(TILTS_ALL)), [f"{t:+d}" for t in TILTS_ALL], fontsize=7)
    ax.set_xlabel("pan (°)")
    ax.set_ylabel("tilt (°)")
    ax.set_title(title, fontsize=9)
    for (r, c), v in np.ndenumerate(grid):
        if np.isfinite(v):
            ax.text(c, r, fmt(v), ha="center", va="center", fontsize=6,
                    color="white" if (v - vmin) / (vmax - vmin) < 0.45 else "black")
    return im


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hpid", required=True, metavar="PATH")
    p.add_argument("--cache-dir", metavar="PATH")
    args = p.parse_args(argv)

    real = hpid_detections(args.hpid, args.cache_dir)
    synthetic = hpid_detections(layout_folder(load_synthetic(cache_dir=args.cache_dir), args.cache_dir), args.cache_dir)
    err = box_error(real)
    train = err["size"][:TRAIN_SERIES]
    print(f"BOX_SCALE check: median annotated/detected size on the train persons = "
          f"{np.nanmedian(1 / train):.3f} (the crop uses {BOX_SCALE})")
    for name, det in (("HPID", real), ("procedural heads", synthetic)):
        print(f"{name}: {det.detector}: {det.found.sum()} of {det.found.size} frames "
              f"({100 * det.found.mean():.1f}%), frontal {det.found[:, POSES.index((0, 0))].mean():.2f}")

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for ax, (name, det) in zip(axes, (("real HPID, 15 persons x 2 series", real),
                                     ("procedural heads, 15 x 2 (the HPID-layout export)", synthetic)), strict=True):
        im = heat(ax, per_pose(det.found.astype(float)), f"{name}: {100 * det.found.mean():.0f}% found",
                  "viridis", 0, 1, lambda v: f"{v:.2f}")
    fig.colorbar(im, ax=axes, shrink=0.8, label="detection rate")
    fig.suptitle("dlib HOG face detector on the full frames (upsample 0, adjust_threshold -0.5)", fontsize=10)
    fig.savefig(DOCS / "detector_rate.png", dpi=120)

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), constrained_layout=True)
    offset = np.hypot(err["dx"], err["dy"])
    for ax, (grid, title, cmap, lo, hi, fmt) in zip(axes, (
            (per_pose(offset, np.nanmedian), "centre offset (annotated box sizes), median", "magma_r", 0, 0.4,
             lambda v: f"{v:.2f}"),
            (per_pose(err["dx"], np.nanmedian), "centre offset x (+: right), median", "coolwarm", -0.3, 0.3,
             lambda v: f"{v:+.2f}"),
            (per_pose(err["size"], np.nanmedian), "size / annotated size, median", "viridis", 0.8, 1.8,
             lambda v: f"{v:.2f}")), strict=True):
        fig.colorbar(heat(ax, grid, title, cmap, lo, hi, fmt), ax=ax, shrink=0.8)
    fig.suptitle(f"the detector's box against the HPID annotation, per pose (frames with a box; the crop scales "
                 f"it by {BOX_SCALE})", fontsize=10)
    fig.savefig(DOCS / "detector_box_error.png", dpi=120)

    with open(DOCS / "detector_hpid.csv", "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["tilt", "pan", "hpid_rate", "procedural_rate", "hpid_offset_median", "hpid_dx_median",
                      "hpid_dy_median", "hpid_size_median"])
        for i, (t, p_) in enumerate(POSES):
            found = real.found[:, i]
            med = [np.nanmedian(v[:, i]) if found.any() else float("nan")
                   for v in (offset, err["dx"], err["dy"], err["size"])]
            out.writerow([t, p_, f"{found.mean():.3f}", f"{synthetic.found[:, i].mean():.3f}",
                          *(f"{v:.3f}" for v in med)])
    print(f"wrote {DOCS / 'detector_rate.png'}, {DOCS / 'detector_box_error.png'}, {DOCS / 'detector_hpid.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
