"""Table II with the face detector in the loop: the real HPID's test persons cropped at dlib's boxes (fallback
'keep'), the paper's protocol on the lookup backend. The rows docs and README report, to the digit; the
annotated rows beside them are tests/test_table2.py's and tests/test_shipped_agents.py's."""
from pathlib import Path

import pytest

from mjfrontal.agents import make_agent
from mjfrontal.data.hpid import load_hpid
from mjfrontal.evaluation import evaluate

pytestmark = pytest.mark.usefixtures("one_thread")

MODELS = Path(__file__).resolve().parents[1] / "models"

# agent spec (None: the authors' final.model), (test reward, |tilt|, |pan|) with detector crops
DETECTOR_TEST_ROWS = [
    (None, (6.06, 15.96, 17.43)),
    ("dqn-default-hpid.safetensors", (7.80, 16.44, 17.10)),
    ("pose-hpid.safetensors", (8.06, 12.00, 5.31)),
    # trained on the detector crops of persons 1-10 (training/train_dqn_detector.py)
    ("dqn-default-hpid-detector.safetensors", (8.84, 11.22, 6.63)),
    # the pose regressor on them (train_pose_regressor.py --crop detector --shift 6): inside the 8/8 deg goal
    ("pose-hpid-detector.safetensors", (10.72, 6.87, 5.01)),
]


@pytest.fixture(scope="module")
def detector_faces(hpid_path, cache_dir):
    return load_hpid(hpid_path, cache_dir=cache_dir, progress=False, crop="detector", fallback="keep")


@pytest.mark.parametrize("name, row", DETECTOR_TEST_ROWS, ids=[n or "final.model" for n, _ in DETECTOR_TEST_ROWS])
def test_table_ii_with_detector_crops(name, row, detector_faces, reference_model):
    agent = make_agent(f"keras:{reference_model}" if name is None else str(MODELS / name))
    (result,) = evaluate(agent, splits=("test",), faces=detector_faces, backend="lookup", progress=False)
    got = (round(result.mean_reward, 2), round(result.mean_abs_tilt, 2), round(result.mean_abs_pan, 2))
    assert got == row


@pytest.mark.parametrize("name, row", [("dqn-default-hpid-detector.safetensors", (10.12, 9.21, 1.95)),
                                       ("pose-hpid-detector.safetensors", (12.48, 5.46, 2.58))])
def test_the_detector_trained_agents_on_annotated_crops(name, row, faces):
    (result,) = evaluate(make_agent(str(MODELS / name)), splits=("test",), faces=faces, backend="lookup",
                         progress=False)
    assert (round(result.mean_reward, 2), round(result.mean_abs_tilt, 2), round(result.mean_abs_pan, 2)) == row
