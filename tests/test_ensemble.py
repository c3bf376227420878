"""Q-network ensembles: one file, greedy on the mean Q-value of its members; an ensemble recipe trains its
members as the runs of their own seeds would be, and resumes."""
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from mjfrontal.agents import make_agent
from mjfrontal.agents.ensemble import ensemble_qnets, load_qnet_ensemble
from mjfrontal.agents.mirror import MirrorAverage
from mjfrontal.agents.qnet import load_qnet
from mjfrontal.agents.weights import WeightsError
from mjfrontal.cli import main
from mjfrontal.training import train
from mjfrontal.training.recipes import Recipe, get_recipe

pytestmark = pytest.mark.usefixtures("one_thread")
MODELS = Path(__file__).resolve().parents[1] / "models"
MEMBERS = [MODELS / "dqn-default-hpid.safetensors", MODELS / "dqn-default-synthetic.safetensors",
           MODELS / "sim2real-dqn-v3.safetensors"]  # three shipped DQNs
SHORT = {"total_steps": 200, "eval_every": 100, "eval_episodes": 2}


@pytest.fixture(scope="module")
def frames(synthetic_faces):
    return np.asarray(synthetic_faces.grid[:2].reshape(-1, 64, 64, 3))  # every pose of two procedural series


def test_an_ensemble_acts_on_its_members_mean_q_value(tmp_path, frames):
    path = ensemble_qnets(MEMBERS, tmp_path / "ensemble.safetensors")
    ensemble, members = make_agent(str(path)), [load_qnet(p) for p in MEMBERS]
    for obs in frames:
        q = np.mean([m.q_values(obs) for m in members], axis=0)
        np.testing.assert_allclose(ensemble.q_values(obs), q, rtol=1e-5, atol=1e-6)
        assert ensemble.act(obs, {}) == int(np.argmax(q))
    actions = {tuple(m.act(obs, {}) for m in members) for obs in frames}
    assert len(actions) > 1  # the members disagree somewhere: the mean is not one member's


def test_cli_writes_an_ensemble_and_refuses_bad_members_before_writing(tmp_path, capsys):
    out = tmp_path / "e.safetensors"
    assert main(["ensemble", *map(str, MEMBERS[:2]), "--out", str(out)]) == 0
    assert "mean Q-value of 2 Q-networks" in capsys.readouterr().out
    assert load_qnet_ensemble(out).net.members.__len__() == 2
    bad = tmp_path / "bad.safetensors"
    assert main(["ensemble", str(MEMBERS[0]), "--out", str(bad)]) == 2
    assert "at least 2 Q-network files, got 1" in capsys.readouterr().err
    pose = MODELS / "pose-synthetic.safetensors"
    assert main(["ensemble", str(MEMBERS[0]), str(pose), "--out", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(pose) in err and "not a mjfrontal Q-network" in err
    assert not bad.exists() and not list(tmp_path.glob(".*tmp*"))


def test_a_damaged_ensemble_file_is_refused_by_name(tmp_path):
    good = ensemble_qnets(MEMBERS[:2], tmp_path / "e.safetensors")
    tensors = load_file(str(good))
    meta = {"format": "mjfrontal-qnet-ensemble-v1", "input": "rgb01", "layout": "NCHW"}
    cases = {"count.safetensors": (tensors, {**meta, "members": "two"}, "members='two'"),
             "short.safetensors": ({k: v for k, v in tensors.items() if not k.startswith("member1.")},
                                   {**meta, "members": "2"}, "missing tensor"),
             "nan.safetensors": ({**tensors, "member1.head.0.weight": tensors["member1.head.0.weight"] * np.nan},
                                 {**meta, "members": "2"}, "NaN")}
    for name, (content, metadata, message) in cases.items():
        save_file({k: v.contiguous() for k, v in content.items()}, str(tmp_path / name), metadata=metadata)
        with pytest.raises(WeightsError, match=message) as info:
            make_agent(str(tmp_path / name))
        assert name in str(info.value)


def test_the_onnx_export_of_an_ensemble_gives_its_q_values(tmp_path, frames):
    pytest.importorskip("onnxruntime", reason="the deploy extra (onnx, onnxruntime) is not installed")
    from mjfrontal.deploy import OnnxAgent, export_onnx

    agent = load_qnet_ensemble(ensemble_qnets(MEMBERS, tmp_path / "e.safetensors"))
    onnx = OnnxAgent(export_onnx(agent, tmp_path / "e.onnx"))
    worst = max(np.abs(onnx.q_values(x) - agent.q_values(x)).max() for x in frames[::5])
    assert worst < 1e-5, worst


def test_bad_member_counts_are_refused():
    with pytest.raises(ValueError, match="members=0 \\(expected an integer >= 1\\)"):
        Recipe("x", "", members=0)
    with pytest.raises(ValueError, match="members=2 with algorithm='pose'"):
        Recipe("x", "", algorithm="pose", members=2)
    with pytest.raises(ValueError, match="mirror=True with members=1 \\(the mirror average is an ensemble's\\)"):
        Recipe("x", "", mirror=True)
    with pytest.raises(ValueError, match="mirror='yes' \\(expected True or False\\)"):
        Recipe("x", "", members=2, mirror="yes")
    assert get_recipe("sim2real").member_seeds(3) == (7, 8, 9)  # the main job's seed 3, as shipped
    assert get_recipe("sim2real-24-4").member_seeds(3) == (3,)


def _same(a, b):
    ta, tb = load_file(str(a)), load_file(str(b))
    return ta.keys() == tb.keys() and all(torch.equal(ta[k], tb[k]) for k in ta)


def test_an_ensemble_recipe_trains_the_runs_of_its_member_seeds_and_resumes(tmp_path, cache_dir):
    recipe = get_recipe("smoke").replace(name="smoke-pair", members=2, mirror=True)
    out = tmp_path / "pair"
    summary = train(recipe, seed=2, out=out, cache_dir=cache_dir, progress=False, **SHORT)
    assert [m["out_dir"] for m in summary["members"]] == [str(out / "member1"), str(out / "member2")]
    alone = train("smoke", seed=4, out=tmp_path / "alone", cache_dir=cache_dir, progress=False, **SHORT)
    assert _same(out / "member2" / "best.safetensors", alone["best"]["path"])  # member 2 of seed 2 is seed 4
    assert json.loads((out / "member1" / "config.json").read_text())["seed"] == 3
    with safe_open(str(out / "best.safetensors"), "pt") as f:
        assert {k: f.metadata()[k] for k in ("recipe", "seed", "member_seeds", "mirror")} == {
            "recipe": "smoke-pair", "seed": "2", "member_seeds": "3,4", "mirror": "true"}
    assert isinstance(make_agent(str(out / "best.safetensors")).net, MirrorAverage)
    ensemble = load_file(str(out / "best.safetensors"))
    member1 = load_file(str(out / "member1" / "best.safetensors"))
    assert all(torch.equal(ensemble[f"member0.{k}"], v) for k, v in member1.items())

    with pytest.raises(FileExistsError, match="already holds a run"):
        train(recipe, seed=2, out=out, cache_dir=cache_dir, progress=False, **SHORT)
    (out / "member2" / "summary.json").unlink()  # as if stopped after member 2's last checkpoint
    (out / "best.safetensors").unlink()
    written = {i: (out / f"member{i}" / "config.json").stat().st_mtime_ns for i in (1, 2)}
    again = train(out=out, resume=True, cache_dir=cache_dir, progress=False)
    assert (out / "member1" / "config.json").stat().st_mtime_ns == written[1]  # finished: read back, not run
    assert (out / "member2" / "config.json").stat().st_mtime_ns != written[2]  # resumed
    assert again["members"][0] == summary["members"][0]
    assert _same(out / "member2" / "best.safetensors", alone["best"]["path"])
    assert (out / "best.safetensors").is_file()


def test_adabn_of_an_ensemble_adapts_each_member_as_alone(tmp_path, frames):
    from mjfrontal.agents.adapt import adapt_batch_norm
    from mjfrontal.agents.qnet import rgb01_preprocess

    agent = load_qnet_ensemble(ensemble_qnets(MEMBERS[:2], tmp_path / "e.safetensors"))
    adapted = adapt_batch_norm(agent.net, frames, rgb01_preprocess)
    for member, alone in zip(adapted.members, MEMBERS[:2], strict=True):
        expected = adapt_batch_norm(load_qnet(alone).net, frames, rgb01_preprocess).state_dict()
        assert all(torch.equal(v, expected[k]) for k, v in member.state_dict().items())
