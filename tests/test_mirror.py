"""The mirror average (rule 24-9): Q-values of a mirrored frame are those of the frame, left and right swapped."""
from pathlib import Path

import numpy as np
import pytest
import torch

from mjfrontal.agents import make_agent
from mjfrontal.agents.mirror import MIRRORED_ACTIONS, MirrorAverage
from mjfrontal.envs.frontal_shot import ACTIONS

pytestmark = pytest.mark.usefixtures("one_thread")
MODELS = Path(__file__).resolve().parents[1] / "models"


def test_each_action_mirrors_to_the_opposite_pan_step():
    names = [ACTIONS[j][0] for j in MIRRORED_ACTIONS]
    assert names == ["stay", "up", "down", "right", "left"]
    assert all(MIRRORED_ACTIONS[j] == i for i, j in enumerate(MIRRORED_ACTIONS))


@pytest.mark.parametrize("model", ["sim2real-dqn-v4.safetensors", "dqn-default-synthetic.safetensors"])
def test_the_mirror_average_is_mirror_symmetric_where_the_network_is_not(model, synthetic_faces):
    agent = make_agent(str(MODELS / model))
    frames = agent.preprocess(torch.from_numpy(np.asarray(synthetic_faces.grid[:2].reshape(-1, 64, 64, 3))))
    swap = list(MIRRORED_ACTIONS)
    mirrored = MirrorAverage(agent.net).eval()
    with torch.inference_mode():
        plain_gap = (agent.net(frames.flip(-1))[:, swap] - agent.net(frames)).abs().max()
        q, q_flipped = mirrored(frames), mirrored(frames.flip(-1))
    torch.testing.assert_close(q_flipped[:, swap], q, rtol=1e-5, atol=1e-5)
    assert plain_gap > 1e-2  # the trained network alone is not: the average changes what it does
    halves = 0.5 * (agent.net(frames) + agent.net(frames.flip(-1))[:, swap])
    torch.testing.assert_close(q, halves.detach(), rtol=1e-5, atol=1e-5)


MEMBERS = [MODELS / "dqn-default-hpid.safetensors", MODELS / "dqn-default-synthetic.safetensors"]


def test_an_ensemble_file_that_says_mirror_loads_as_its_mirror_average(tmp_path, synthetic_faces, capsys):
    from mjfrontal.cli import main

    out = tmp_path / "m.safetensors"
    assert main(["ensemble", *map(str, MEMBERS), "--out", str(out), "--mirror"]) == 0
    assert "mirror average" in capsys.readouterr().out
    agent, plain = make_agent(str(out)), make_agent(str(MEMBERS[0]))
    assert isinstance(agent.net, MirrorAverage) and not isinstance(plain.net, MirrorAverage)
    frames = np.asarray(synthetic_faces.grid[:1].reshape(-1, 64, 64, 3))
    swap = list(MIRRORED_ACTIONS)
    for obs in frames[::7]:
        np.testing.assert_allclose(agent.q_values(obs[:, ::-1].copy())[swap], agent.q_values(obs), rtol=1e-5,
                                   atol=1e-5)


def test_a_bad_mirror_flag_is_refused_by_name(tmp_path):
    from safetensors.torch import load_file, save_file

    from mjfrontal.agents.ensemble import ensemble_qnets
    from mjfrontal.agents.weights import WeightsError

    good = ensemble_qnets(MEMBERS, tmp_path / "e.safetensors")
    bad = tmp_path / "bad.safetensors"
    save_file(load_file(str(good)), str(bad), metadata={"format": "mjfrontal-qnet-ensemble-v1", "input": "rgb01",
                                                         "layout": "NCHW", "members": "2", "mirror": "yes"})
    with pytest.raises(WeightsError, match="bad.safetensors: metadata mirror='yes', expected 'true' or 'false'"):
        make_agent(str(bad))


def test_the_onnx_export_of_a_mirrored_ensemble_gives_its_q_values(tmp_path, synthetic_faces):
    pytest.importorskip("onnxruntime", reason="the deploy extra (onnx, onnxruntime) is not installed")
    from mjfrontal.agents.ensemble import ensemble_qnets
    from mjfrontal.deploy import OnnxAgent, export_onnx

    agent = make_agent(str(ensemble_qnets(MEMBERS, tmp_path / "e.safetensors", mirror=True)))
    onnx = OnnxAgent(export_onnx(agent, tmp_path / "e.onnx"))
    frames = np.asarray(synthetic_faces.grid[:1].reshape(-1, 64, 64, 3))
    worst = max(np.abs(onnx.q_values(x) - agent.q_values(x)).max() for x in frames[::5])
    assert worst < 1e-5, worst


def test_the_shipped_sim2real_agent_is_flown_mirrored():
    mirrored = make_agent(str(MODELS / "sim2real-dqn.safetensors"))
    plain = make_agent(str(MODELS / "sim2real-dqn-v4.safetensors"))  # the same members, before rule 24-9
    assert isinstance(mirrored.net, MirrorAverage) and not isinstance(plain.net, MirrorAverage)
    assert all(torch.equal(a, b) for a, b in zip(mirrored.net.net.state_dict().values(),
                                                 plain.net.state_dict().values(), strict=True))


@pytest.mark.parametrize("model", ["sim2real-dqn.safetensors", "sim2real-dqn-v4.safetensors",
                                   "dqn-default-synthetic.safetensors"])
def test_an_agent_network_written_back_loads_as_the_same_network(model, tmp_path, synthetic_faces):
    from mjfrontal.agents.adapt import adapt_batch_norm
    from mjfrontal.agents.ensemble import save_q_network

    agent = make_agent(str(MODELS / model))
    images = np.asarray(synthetic_faces.grid[:2].reshape(-1, 64, 64, 3))
    adapted = adapt_batch_norm(agent.net, images, agent.preprocess)  # what training/adapt_bn.py writes
    again = make_agent(str(save_q_network(adapted, tmp_path / "a.safetensors", adapted_on="test")))
    assert type(again.net) is type(agent.net)
    assert all(torch.equal(a, b) for a, b in zip(again.net.state_dict().values(), adapted.state_dict().values(),
                                                 strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(again.net.state_dict().values(),
                                                     agent.net.state_dict().values(), strict=True))


def test_a_single_network_flown_mirrored_has_no_file_and_is_refused(tmp_path):
    from mjfrontal.agents.ensemble import save_q_network

    agent = make_agent(str(MEMBERS[0]))
    with pytest.raises(TypeError, match="m.safetensors: cannot write a MirrorAverage"):
        save_q_network(MirrorAverage(agent.net), tmp_path / "m.safetensors")
    assert not (tmp_path / "m.safetensors").exists()
