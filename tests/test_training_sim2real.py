"""Training for real faces with no real image: the sim-to-real set picks the checkpoint on its held-out
procedural persons, and the real HPID, when given, is only scored beside it."""
import csv

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from mjfrontal.agents.init_from import trunk_tensors
from mjfrontal.agents.pose import PoseConfig
from mjfrontal.data.sim2real import Sim2RealSpec, sim2real_faces
from mjfrontal.data.synthetic.capture import Capture
from mjfrontal.training import get_preset
from mjfrontal.training.cli import build_parser, overrides_of, recipe_name
from mjfrontal.training.dqn import train_dqn
from mjfrontal.training.recipes import get_recipe
from mjfrontal.training.trunk import pose_trunk

pytestmark = pytest.mark.usefixtures("one_thread")


def test_the_main_job_trains_the_sim2real_set_without_an_hpid(monkeypatch):
    monkeypatch.delenv("MJFRONTAL_HPID", raising=False)
    args = build_parser().parse_args([])
    recipe = get_recipe(recipe_name(args))
    config = recipe.make_config(**overrides_of(args))
    assert recipe.name == "sim2real" and recipe.dataset == "sim2real"
    assert recipe.members == 3  # rule 24-7: three runs, one agent on their mean Q-value
    assert recipe.mirror  # rule 24-9: flown as its mirror average
    assert config.select_on == "test" and config.augment_shift == 4
    # its DQN starts from a pose regressor fit first (its trunk stage), its convolutions frozen, for 37.5k steps
    assert recipe.stages == ("pose", "dqn") and recipe.trunk == {"epochs": 12}
    assert config.init_from is None and config.freeze == "convolutions"
    assert (config.total_steps, config.eval_every) == (37_500, 12_500)
    assert config.average  # and ends with its checkpoints' average, when that does as well on the held-out ones
    assert overrides_of(build_parser().parse_args(["--no-average"])) == {"average": False}
    assert overrides_of(build_parser().parse_args(["--init-from", "none"])) == {"init_from": None}
    args = build_parser().parse_args(["--recipe", "synthetic"])  # the plain default run on the built-in heads
    config = get_recipe(recipe_name(args)).make_config()
    assert (config.select_on, config.augment_shift, config.average, config.total_steps) == ("train", 0, False, 75_000)
    # training on the real faces is asked for by name; selecting on their test persons (the exam) is refused
    assert get_recipe("default").dataset == "hpid" and get_recipe("default").make_config().select_on == "train"
    with pytest.raises(ValueError, match="exam"):
        get_recipe("sim2real").replace(dataset="hpid").make_config()
    with pytest.raises(ValueError, match="select_on"):
        get_preset("smoke", select_on="valid")


def test_a_configured_hpid_never_switches_the_main_job(monkeypatch, tmp_path):
    monkeypatch.setenv("MJFRONTAL_HPID", str(tmp_path))  # the environment variable alone, as a user may have it
    args = build_parser().parse_args([])
    assert recipe_name(args) == "sim2real" and get_recipe("sim2real").dataset == "sim2real"
    config = get_recipe(recipe_name(args)).make_config(**overrides_of(args))
    assert config.select_on == "test" and config.freeze == "convolutions" and config.average


def test_best_is_picked_on_held_out_persons_and_real_rows_only_inform(tmp_path, cache_dir, billboard_faces):
    faces = sim2real_faces(Sim2RealSpec(seeds=(0,), capture=Capture(), sessions=1), cache_dir=cache_dir,
                           workers=1, progress=False)
    config = get_preset("smoke", select_on="test", total_steps=600, eval_every=200, eval_episodes=10)
    # the procedural billboard stands in for the real HPID here: a second set, scored only
    summary = train_dqn(config, faces, tmp_path / "run", progress=False, real_faces=billboard_faces)
    table = summary["table3"]
    trained = [r for r in table if r["step"] > 0]
    best = max(trained, key=lambda r: r["test_reward"])
    assert summary["best"]["step"] == best["step"] and summary["best"]["select_on"] == "test"
    with open(tmp_path / "run" / "real_hpid.csv") as f:
        real = list(csv.DictReader(f))
    assert [int(r["step"]) for r in real] == [r["step"] for r in table]
    # the exam stays closed: the real rows are the development persons (the train split) alone
    assert list(real[0]) == ["step", "train_reward", "train_tilt", "train_pan"]
    # another set: some row differs, in any column (a short agent may end every episode of both sets at the same
    # tilt, as the test split's did on an AVX-512 CPU, and differ in the pan)
    columns = ("train_reward", "train_tilt", "train_pan")
    assert any(abs(float(r[c]) - t[c]) > 1e-6 for r, t in zip(real, table, strict=True) for c in columns)
    best_weights = (tmp_path / "run" / "best.safetensors").read_bytes()
    assert best_weights == (tmp_path / "run" / "weights" / f"step_{int(best['step']):07d}.safetensors").read_bytes()
    assert np.isfinite([r["test_reward"] for r in table]).all()


def test_the_recipes_pose_trunk_is_fit_once_and_starts_the_dqn(tmp_path, cache_dir):
    faces = sim2real_faces(Sim2RealSpec(seeds=(0,), capture=Capture(), sessions=1), cache_dir=cache_dir,
                           workers=1, progress=False)
    path = pose_trunk(faces, tmp_path / "trunk.safetensors", PoseConfig(epochs=1), progress=False)
    written = path.read_bytes()
    assert pose_trunk(faces, path, PoseConfig(epochs=1), progress=False).read_bytes() == written  # reused
    # a trunk fit with another seed, or on another set, is refused, naming what differs
    with pytest.raises(ValueError, match="trunk.safetensors was fit with another config.*\"seed\": 5"):
        pose_trunk(faces, path, PoseConfig(epochs=1, seed=5), progress=False)
    other = sim2real_faces(Sim2RealSpec(seeds=(1,), capture=Capture(), sessions=1), cache_dir=cache_dir,
                           workers=1, progress=False)
    with pytest.raises(ValueError, match="trunk.safetensors was fit with another data"):
        pose_trunk(other, path, PoseConfig(epochs=1), progress=False)
    assert path.read_bytes() == written
    config = get_preset("smoke", select_on="test", init_from=str(path), freeze="convolutions", total_steps=200,
                        eval_every=200, eval_episodes=4)
    train_dqn(config, faces, tmp_path / "run", progress=False)
    first = load_file(str(tmp_path / "run" / "weights" / "step_0000200.safetensors"))
    trunk = trunk_tensors(path)
    assert all(torch.equal(first[k], v) for k, v in trunk.items() if k.startswith("features."))
    path.write_bytes(written[:100])  # a truncated trunk is refused, naming the file
    with pytest.raises(ValueError, match="trunk.safetensors"):
        pose_trunk(faces, path, PoseConfig(epochs=1), progress=False)


def test_the_checkpoints_average_is_scored_and_kept_when_it_does_as_well(tmp_path, cache_dir, billboard_faces):
    faces = sim2real_faces(Sim2RealSpec(seeds=(0,), capture=Capture(), sessions=1), cache_dir=cache_dir,
                           workers=1, progress=False)
    config = get_preset("smoke", select_on="test", total_steps=600, eval_every=200, eval_episodes=10, average=True)
    out = tmp_path / "run"
    summary = train_dqn(config, faces, out, progress=False, real_faces=billboard_faces)
    steps = [200, 400, 600]
    tensors = [load_file(str(out / "weights" / f"step_{s:07d}.safetensors")) for s in steps]
    average = load_file(str(out / "weights" / "average.safetensors"))
    for name, value in average.items():  # the uniform mean of the trained checkpoints, integer buffers the last's
        if value.is_floating_point():
            want = torch.stack([t[name].double() for t in tensors]).mean(0).float()
            assert torch.equal(value, want), name
        else:
            assert torch.equal(value, tensors[-1][name]), name
    assert not all(torch.equal(average[k], tensors[-1][k]) for k in average)
    with open(out / "average.csv") as f:
        row = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    with open(out / "real_hpid_average.csv") as f:
        real = list(csv.DictReader(f))
    assert len(row) == len(real) == 1 and row[0]["step"] == 600
    best_checkpoint = max((r for r in summary["table3"] if r["step"] > 0), key=lambda r: r["test_reward"])
    kept = row[0]["test_reward"] >= best_checkpoint["test_reward"]
    chosen = out / ("weights/average.safetensors" if kept else f"weights/step_{int(best_checkpoint['step']):07d}"
                    ".safetensors")
    assert (out / "best.safetensors").read_bytes() == chosen.read_bytes()
    assert summary["best"]["step"] == (None if kept else best_checkpoint["step"])
    # a finished run resumed makes and scores the same average again, one row
    table, weights = (out / "average.csv").read_bytes(), [load_file(str(out / p)) for p in
                                                          ("best.safetensors", "weights/average.safetensors")]
    train_dqn(config, faces, out, resume=True, progress=False, real_faces=billboard_faces)
    assert (out / "average.csv").read_bytes() == table
    for path, before in zip(("best.safetensors", "weights/average.safetensors"), weights, strict=True):
        again = load_file(str(out / path))  # rewritten: safetensors orders the metadata as it likes
        assert again.keys() == before.keys() and all(torch.equal(again[k], before[k]) for k in before), path
    # keep_average (rule 24-6): the same run keeps its average whatever its reward
    keeping = get_preset("smoke", select_on="test", total_steps=600, eval_every=200, eval_episodes=10, average=True,
                         keep_average=True)
    kept_run = train_dqn(keeping, faces, tmp_path / "keeping", progress=False)
    assert kept_run["best"]["step"] is None
    assert (tmp_path / "keeping" / "best.safetensors").read_bytes() == \
        (tmp_path / "keeping" / "weights" / "average.safetensors").read_bytes()
    assert (tmp_path / "keeping" / "average.csv").read_bytes() == table  # the same checkpoints, the same average
    with pytest.raises(ValueError, match=r"keep_average=True without average"):
        get_preset("smoke", keep_average=True)
    # off (every preset's default): no average is made
    no_average = get_preset("smoke", select_on="test", total_steps=600, eval_every=200, eval_episodes=10)
    train_dqn(no_average, faces, tmp_path / "plain", progress=False)
    assert not (tmp_path / "plain" / "average.csv").exists()
    assert not (tmp_path / "plain" / "weights" / "average.safetensors").exists()
