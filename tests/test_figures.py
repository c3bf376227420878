"""The paper's figures: learning curves from a run's log, control sequences of an agent."""
import csv

import cv2

from mjfrontal.agents import OracleAgent
from mjfrontal.envs import FrontalShotEnv
from mjfrontal.evaluation.figures import control_sequences, learning_curves


def test_learning_curves_png(tmp_path):
    log = tmp_path / "log.csv"
    with open(log, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "episode", "episode_reward", "epsilon", "mean_q", "loss", "steps_per_s"])
        for i in range(300):
            w.writerow([50 * (i + 1), i + 1, i / 30, 1 - i / 300, "nan" if i < 10 else i / 50, 0.1, 90])
    img = cv2.imread(str(learning_curves(log, tmp_path / "curves.png")))
    assert img is not None and img.shape[1] > img.shape[0] > 300 and img.std() > 10


def test_control_sequences_png(synthetic_faces, tmp_path):
    env = FrontalShotEnv(faces=synthetic_faces, backend="lookup")
    starts = [{"series": 22, "tilt": 30, "pan": -45}, {"series": 25, "tilt": -60, "pan": 90}]
    img = cv2.imread(str(control_sequences(OracleAgent(), env, starts, tmp_path / "seq.png", steps=10, cell=64)))
    assert img.shape == (2 * (64 + 30), 11 * 64, 3)
    # the oracle ends frontal: the last tile of each row is the frontal crop of its series
    for row, s in enumerate((22, 25)):
        tile = img[row * 94:row * 94 + 64, 10 * 64:11 * 64, ::-1].astype(int)
        assert abs(tile[:, :63] - synthetic_faces.crop(s, 0, 0)[:, :63]).mean() < 1
