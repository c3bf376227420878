"""The main job flies: a DQN run trained on the flown MuJoCo quadrotor (billboard) gives the lookup run's
weights and rows, bit for bit, and the main job's recipe trains that way."""
import csv

import pytest
from safetensors.torch import load_file

from mjfrontal.training import get_preset, train_dqn
from mjfrontal.training.recipes import RECIPES

pytestmark = pytest.mark.usefixtures("one_thread")


def _run(faces, out, **fields):
    config = get_preset("smoke", torch_threads=1, **fields)
    summary = train_dqn(config, faces, out, progress=False)
    with open(out / "table3.csv", newline="") as f:
        rows = [{k: v for k, v in row.items() if k != "seconds"} for row in csv.DictReader(f)]
    return summary, load_file(out / "best.safetensors"), rows


def test_a_flown_run_equals_the_lookup_run_bit_for_bit(billboard_faces, tmp_path):
    lookup = _run(billboard_faces, tmp_path / "lookup")
    flown = _run(billboard_faces, tmp_path / "flown", backend="mujoco")  # trained and scored flown
    scored_on_replay = _run(billboard_faces, tmp_path / "replay", backend="mujoco", eval_backend="lookup")
    assert lookup[2] and lookup[1]
    for other in (flown, scored_on_replay):
        assert other[0]["steps"] == lookup[0]["steps"] and other[0]["episodes"] == lookup[0]["episodes"]
        assert other[1].keys() == lookup[1].keys()
        for name, tensor in lookup[1].items():
            assert other[1][name].equal(tensor), name
        assert other[2] == lookup[2]  # the Table III rows


def test_the_main_job_trains_flown_and_scores_on_the_replay():
    config = RECIPES["sim2real"].make_config()
    assert config.backend == "mujoco" and config.eval_backend == "lookup"


def test_a_bad_eval_backend_is_named():
    with pytest.raises(ValueError, match=r"eval_backend='flown' \(expected one of \('lookup', 'mujoco'\)"):
        get_preset("smoke", eval_backend="flown")
