"""The agents shipped in models/ load and keep the numbers the README reports."""
from pathlib import Path

import pytest

from mjfrontal.agents import make_agent
from mjfrontal.evaluation import evaluate

pytestmark = pytest.mark.usefixtures("one_thread")  # batch-1 inference: one thread is fastest

MODELS = Path(__file__).resolve().parents[1] / "models"


def test_dqn_default_hpid_keeps_its_table_ii_row(faces):
    path = MODELS / "dqn-default-hpid.safetensors"
    assert path.stat().st_size < 1_000_000
    train, test = evaluate(make_agent(str(path)), faces=faces, backend="lookup", progress=False)
    assert (round(train.mean_reward, 2), train.mean_abs_tilt, train.mean_abs_pan) == (16.97, 0.36, 0.33)
    assert (round(test.mean_reward, 2), test.mean_abs_tilt, test.mean_abs_pan) == (13.11, 5.91, 1.29)
    assert test.mean_abs_tilt <= 6 and test.mean_abs_pan <= 6  # half the paper's test error, or better
