"""The sim-to-real figures, from the real HPID (scored only) and the procedural heads.

``docs/sim2real_crops.png``: real and procedural crops at the same poses, side by side: the real HPID (person
1, a development person), the built-in heads as they were always rendered, the calibrated geometry
(``mjfrontal.data.sim2real.SIM2REAL_GEOMETRY``), the sim-to-real set's capture (``SIM2REAL_CAPTURE``: that
geometry in a randomised studio per series, on textured skin), and its kornia-randomised copies.

``docs/sim2real_pose.png``: a pose regressor's mean predicted tilt and pan against the true ones on the real
persons 1-10 (the exam persons 11-15 only with --reveal-test), before (trained on the heads as shipped) and
after (the sim-to-real set: the earlier regressor and the main job's).

    python docs/make_sim2real_figure.py --hpid ../shared/hpid
"""
import argparse
from pathlib import Path

import cv2
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from mjfrontal.agents.pose import load_pose_net, predict  # noqa: E402
from mjfrontal.data import PANS, TILTS, load_hpid  # noqa: E402
from mjfrontal.data.kornia_sessions import kornia_crops  # noqa: E402
from mjfrontal.data.sim2real import SIM2REAL_CAPTURE, SIM2REAL_GEOMETRY  # noqa: E402
from mjfrontal.data.synthetic.dataset import load_synthetic  # noqa: E402

HERE = Path(__file__).resolve().parent
POSES = ((-60, 0), (-30, 0), (0, 0), (30, 0), (60, 0), (0, -90), (0, -45), (0, 45), (0, 90), (30, 60))
LABEL_W = 170


def _row(crops: list[np.ndarray], label: str, cell: int = 96) -> np.ndarray:
    tiles = [cv2.resize(c[..., ::-1], (cell, cell), interpolation=cv2.INTER_NEAREST) for c in crops]
    head = np.full((cell, LABEL_W, 3), 255, np.uint8)
    for i, line in enumerate(label.split("\n")):
        cv2.putText(head, line, (4, 22 + 20 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return np.hstack([head] + tiles)


def crops_figure(real, out: str) -> None:
    plain = load_synthetic()
    geometry = load_synthetic(capture=SIM2REAL_GEOMETRY, workers=2)
    studio = load_synthetic(capture=SIM2REAL_CAPTURE, workers=2)
    s = 0  # person 1, series 1; procedural person 1 likewise
    pick = lambda faces: [faces.crop(s, *p) for p in POSES]  # noqa: E731
    rows = [_row(pick(real), "real HPID\nperson 1"),
            _row(pick(plain), "procedural\n(as shipped)"),
            _row(pick(geometry), "calibrated\ngeometry"),
            _row(pick(studio), "+ randomised studio\nand textures"),
            _row(list(kornia_crops(np.stack(pick(studio)), seed=1)), "+ kornia\nrandomisation")]
    header = np.full((26, rows[0].shape[1], 3), 255, np.uint8)
    for i, (t, p) in enumerate(POSES):
        cv2.putText(header, f"{t:+d},{p:+d}", (LABEL_W + 96 * i + 14, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(out, np.vstack([header] + rows), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {out}")


def pose_figure(real, nets: dict[str, str], out: str, reveal_test: bool = False) -> None:
    test = tuple(range(20, 30)) if reveal_test else tuple(range(20))
    who = "real test persons 11-15" if reveal_test else "real persons 1-10"
    images = np.asarray(real.grid[list(test)]).reshape(-1, 64, 64, 3)
    truth = np.tile(np.array([(t, p) for t in TILTS for p in PANS], float), (len(test), 1))
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.2))
    for label, path in nets.items():
        pred = predict(load_pose_net(path), images)
        for k, (ax, values) in enumerate(zip(axes, (TILTS, PANS), strict=True)):
            means = [pred[truth[:, k] == v, k].mean() for v in values]
            mae = np.abs(pred[:, k] - truth[:, k]).mean()
            ax.plot(values, means, "o-", label=f"{label} (MAE {mae:.1f}°)")
    for ax, name, values in zip(axes, ("tilt", "pan"), (TILTS, PANS), strict=True):
        ax.plot(values, values, "k--", lw=1, label="perfect")
        ax.set(xlabel=f"true {name} (°)", ylabel=f"mean predicted {name} (°)",
               title=f"{name}, {who}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hpid", required=True)
    parser.add_argument("--before", default="models/pose-synthetic.safetensors")
    parser.add_argument("--after-v1", default="models/sim2real-pose-v1.safetensors")
    parser.add_argument("--after", default="models/sim2real-pose-v2.safetensors")
    parser.add_argument("--reveal-test", action="store_true",
                        help="the pose figure on the exam persons 11-15: once per shipped model")
    args = parser.parse_args()
    real = load_hpid(args.hpid)
    crops_figure(real, str(HERE / "sim2real_crops.png"))
    pose_figure(real, {"before: heads as shipped": args.before, "after: sim2real-pose-v1": args.after_v1,
                       "after: sim2real-pose (main job)": args.after},
                str(HERE / "sim2real_pose.png"), args.reveal_test)


if __name__ == "__main__":
    main()
