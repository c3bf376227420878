"""On-drone deployment: the ONNX export runs in onnxruntime with torch's outputs and the same decisions."""
from pathlib import Path

import numpy as np
import pytest

from mjfrontal.agents import keras_agent, make_agent
from mjfrontal.cli import main
from mjfrontal.deploy import OnnxAgent, export_onnx
from mjfrontal.evaluation import evaluate

pytestmark = pytest.mark.usefixtures("one_thread")  # batch-1 inference: one thread is fastest

OURS = Path(__file__).resolve().parents[1] / "models" / "dqn-default-hpid.safetensors"  # a shipped agent


@pytest.fixture(scope="module")
def exported(reference_model, tmp_path_factory):
    agent = keras_agent(str(reference_model))
    return agent, export_onnx(agent, tmp_path_factory.mktemp("onnx") / "final.onnx")


def test_outputs_equal_torch(exported, faces):
    agent, path = exported
    onnx = OnnxAgent(path)
    crops = np.asarray(faces.grid[::3].reshape(-1, 64, 64, 3))
    worst = max(np.abs(onnx.q_values(x) - agent.q_values(x)).max() for x in crops)
    assert worst < 1e-5, worst


def test_onnx_agent_reproduces_table_ii(exported, faces):
    _, path = exported
    train, test = evaluate(make_agent(str(path)), faces=faces, backend="lookup", progress=False)
    assert (round(train.mean_reward, 2), train.mean_abs_tilt, train.mean_abs_pan) == (15.63, 1.26, 4.38)
    assert (round(test.mean_reward, 2), test.mean_abs_tilt, test.mean_abs_pan) == (7.40, 12.12, 11.34)


def test_cli_export_and_bad_files(tmp_path, capsys):
    assert main(["export-onnx", "--agent", str(OURS), "--out", str(tmp_path / "q.onnx")]) == 0
    assert (tmp_path / "q.onnx").stat().st_size > 100_000 and not list(tmp_path.glob(".*.tmp"))
    assert main(["export-onnx", "--agent", "stay", "--out", str(tmp_path / "s.onnx")]) == 2
    assert "not a Q-network agent" in capsys.readouterr().err
    (tmp_path / "junk.onnx").write_bytes(b"junk")
    with pytest.raises(ValueError, match="junk.onnx: not a loadable ONNX model"):
        OnnxAgent(tmp_path / "junk.onnx")


def test_cli_exports_the_authors_agent(reference_model, tmp_path):
    assert main(["export-onnx", "--agent", f"keras:{reference_model}", "--out", str(tmp_path / "q.onnx")]) == 0
    assert (tmp_path / "q.onnx").stat().st_size > 100_000 and not list(tmp_path.glob(".*.tmp"))


def _assert_folded(path) -> None:
    """No preprocessing op is left before the first convolution."""
    import onnx

    ops = [n.op_type for n in onnx.load(str(path)).graph.node]
    assert ops.index("Conv") <= 2 and not {"Sub", "Slice", "Div", "Gather"} & set(ops), ops


def test_preprocessing_is_folded_into_the_first_convolution(exported):
    _assert_folded(exported[1])  # the authors' BGR mean subtraction


def test_our_agents_fold_their_preprocessing_too(synthetic_faces, tmp_path):
    import torch

    from mjfrontal.deploy.onnx import _channel_affine

    # our own agents (RGB / 255) fold the same way, and keep torch's outputs
    ours = make_agent(str(OURS))
    path = export_onnx(ours, tmp_path / "ours.onnx")
    _assert_folded(path)
    onnx_ours = OnnxAgent(path)
    crops = np.asarray(synthetic_faces.grid[1::7].reshape(-1, 64, 64, 3))
    assert max(np.abs(onnx_ours.q_values(x) - ours.q_values(x)).max() for x in crops) < 1e-5
    # a preprocessing that is not a per-pixel colour map is left as it is
    assert _channel_affine(lambda x: (x.permute(0, 3, 1, 2).float() / 255) ** 2) == (None, None)
    a, d = _channel_affine(lambda x: x.flip(-1).permute(0, 3, 1, 2).float() - 7)
    assert torch.equal(a, torch.eye(3, dtype=torch.float64).flip(1)) and torch.equal(d, torch.full((3,), -7.0,
                                                                                                     dtype=torch.float64))
