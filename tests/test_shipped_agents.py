"""The agents shipped in models/ load and keep the numbers the README reports (the paper's protocol)."""
from pathlib import Path

import pytest

from mjfrontal.agents import make_agent
from mjfrontal.evaluation import evaluate

pytestmark = pytest.mark.usefixtures("one_thread")  # batch-1 inference: one thread is fastest

MODELS = Path(__file__).resolve().parents[1] / "models"

# file, data, backend, (train reward, tilt, pan), (test reward, tilt, pan)
SHIPPED = [
    ("dqn-default-hpid.safetensors", "hpid", "lookup", (16.97, 0.36, 0.33), (13.11, 5.91, 1.29)),
    ("dqn-default-synthetic.safetensors", "synthetic", "lookup", (17.02, 0.12, 0.18), (13.51, 4.38, 1.71)),
    ("pose-hpid.safetensors", "hpid", "lookup", (15.45, 0.48, 3.51), (10.88, 6.75, 4.38)),
    ("pose-synthetic.safetensors", "synthetic", "lookup", (16.69, 0.48, 0.00), (16.15, 0.66, 1.17)),
]


@pytest.mark.parametrize("name, data, backend, train_row, test_row", SHIPPED, ids=[s[0] for s in SHIPPED])
def test_shipped_agent_keeps_its_rows(name, data, backend, train_row, test_row, request):
    path = MODELS / name
    assert path.stat().st_size < 1_000_000
    faces = request.getfixturevalue("faces" if data == "hpid" else "synthetic_faces")
    agent = make_agent(str(path))
    train, test = evaluate(agent, faces=faces, backend=backend, progress=False,
                           continuous=getattr(agent, "continuous", False))
    assert (round(train.mean_reward, 2), round(train.mean_abs_tilt, 2), round(train.mean_abs_pan, 2)) == train_row
    assert (round(test.mean_reward, 2), round(test.mean_abs_tilt, 2), round(test.mean_abs_pan, 2)) == test_row

