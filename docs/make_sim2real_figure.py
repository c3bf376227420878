"""Real and procedural crops at the same poses, side by side: the real HPID (person 11, a test person), the
built-in heads as they were always rendered, a calibrated capture (face box 0.8) and its randomised versions
(a randomised studio session, then the kornia image randomisation).

    python docs/make_sim2real_figure.py --hpid ../shared/hpid      # writes docs/sim2real_crops.png
"""
import argparse
from pathlib import Path

import cv2
import numpy as np

from mjfrontal.data import load_hpid
from mjfrontal.data.randomize import randomize_crops
from mjfrontal.data.synthetic.capture import Capture
from mjfrontal.data.synthetic.dataset import load_synthetic

POSES = ((-60, 0), (-30, 0), (0, 0), (30, 0), (60, 0), (0, -90), (0, -45), (0, 45), (0, 90), (30, 60))
LABEL_W = 170


def _row(crops: list[np.ndarray], label: str, cell: int = 96) -> np.ndarray:
    tiles = [cv2.resize(c[..., ::-1], (cell, cell), interpolation=cv2.INTER_NEAREST) for c in crops]
    head = np.full((cell, LABEL_W, 3), 255, np.uint8)
    for i, line in enumerate(label.split("\n")):
        cv2.putText(head, line, (4, 22 + 20 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return np.hstack([head] + tiles)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hpid", required=True)
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "sim2real_crops.png"))
    args = parser.parse_args()
    real = load_hpid(args.hpid)
    plain = load_synthetic()
    tight = load_synthetic(capture=Capture(box_scale=0.8), workers=2)
    session = load_synthetic(capture=Capture(box_scale=0.8, randomize=True), workers=2)
    s = 20  # person 11, series 1; procedural person 11 likewise
    pick = lambda faces: [faces.crop(s, *p) for p in POSES]  # noqa: E731
    rows = [_row(pick(real), "real HPID\nperson 11"),
            _row(pick(plain), "procedural\n(as shipped)"),
            _row(pick(tight), "procedural\nbox 0.8"),
            _row(pick(session), "box 0.8 +\nrandom session"),
            _row(list(randomize_crops(np.stack(pick(session)), seed=1)), "+ kornia\nrandomisation")]
    header = np.full((26, rows[0].shape[1], 3), 255, np.uint8)
    for i, (t, p) in enumerate(POSES):
        cv2.putText(header, f"{t:+d},{p:+d}", (LABEL_W + 96 * i + 14, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(args.out, np.vstack([header] + rows), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
