"""Fidelity: the authors' agent in our env reproduces the paper's Table II."""
import subprocess
import sys

import numpy as np
import pytest
import torch

from mjfrontal.agents import OracleAgent, StayAgent, keras_agent, load_keras_weights
from mjfrontal.evaluation import evaluate
from mjfrontal.evaluation.reference_replay import replay_evaluate

pytestmark = pytest.mark.usefixtures("one_thread")  # batch-1 inference: one thread is fastest

# Table II of the paper (mean reward, mean |tilt|, mean |pan|); Stay has no reward in the paper.
PAPER = {("drl", "train"): (15.63, 1.26, 4.38), ("drl", "test"): (7.40, 12.12, 11.34),
         ("stay", "train"): (None, 29.94, 48.24), ("stay", "test"): (None, 29.37, 48.93)}


def _check_exact(result, expected):
    reward, tilt, pan = expected
    if reward is not None:
        assert round(result.mean_reward, 2) == reward, result
    assert (round(result.mean_abs_tilt, 2), round(result.mean_abs_pan, 2)) == (tilt, pan), result


def _check_close(result, expected):
    reward, tilt, pan = expected
    if reward is not None:
        assert abs(result.mean_reward - reward) <= 0.05, result
    assert abs(result.mean_abs_tilt - tilt) <= 0.2 and abs(result.mean_abs_pan - pan) <= 0.2, result


def test_authors_agent_reproduces_table_ii_lookup(faces, reference_model):
    for key, agent in (("drl", keras_agent(str(reference_model))), ("stay", StayAgent())):
        for result in evaluate(agent, faces=faces, backend="lookup", progress=False):
            _check_exact(result, PAPER[(key, result.split)])


def test_authors_agent_reproduces_table_ii_flown(faces, reference_model):
    """The same agent on the MuJoCo-flown, rendered drone: within 0.05 reward and 0.2 degrees."""
    for key, agent in (("drl", keras_agent(str(reference_model))), ("stay", StayAgent())):
        for result in evaluate(agent, faces=faces, backend="mujoco", progress=False):
            _check_close(result, PAPER[(key, result.split)])


def test_oracle_is_the_limit(synthetic_faces):
    for result in evaluate(OracleAgent(), faces=synthetic_faces, backend="lookup", progress=False):
        assert result.mean_abs_tilt == 0.0 and result.mean_abs_pan == 0.0


def test_cli_prints_table_ii(hpid_path, reference_model, cache_dir, tmp_path):
    out = subprocess.run([sys.executable, "-m", "mjfrontal.cli", "evaluate", "--agent", f"keras:{reference_model}",
                          "--hpid", str(hpid_path), "--cache-dir", str(cache_dir), "--json", str(tmp_path / "r.json")],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-3000:]
    out = out.stdout
    rows = {tuple(c.strip() for c in line.split("|")[1:3]): line for line in out.splitlines() if line.startswith("| ")}
    assert "| 15.63 | 1.26 | 4.38 |" in rows[("D-RL keras:final.model", "train")]
    assert "| 7.40 | 12.12 | 11.34 |" in rows[("D-RL keras:final.model", "test")]
    assert "| 29.94 | 48.24 |" in rows[("stay", "train")] and "| 29.37 | 48.93 |" in rows[("stay", "test")]
    assert (tmp_path / "r.json").read_text().count('"split"') == 4


@pytest.mark.parametrize("seed", [7, 2024])
def test_other_seeds_match_an_independent_reimplementation(faces, reference_model, seed):
    net = load_keras_weights(reference_model)

    def q_bgr(x):
        with torch.inference_mode():
            return net(torch.tensor(x, dtype=torch.float32).permute(2, 0, 1)[None])[0].numpy()

    agent = keras_agent(str(reference_model))
    for result, (lo, hi) in zip(evaluate(agent, faces=faces, backend="lookup", seed=seed, episodes=200,
                                         progress=False),
                                ((0, 20), (20, 30)), strict=True):
        expected = replay_evaluate(q_bgr, faces, lo, hi, seed, episodes=200)
        np.testing.assert_allclose((result.mean_reward, result.mean_abs_tilt, result.mean_abs_pan), expected,
                                   rtol=0, atol=1e-9)
