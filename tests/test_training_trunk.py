"""A DQN whose trunk starts from another network we trained (a pose regressor), its convolutions frozen or not;
the pose trunk's own fit checkpointed per epoch and resumed bit for bit."""
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from mjfrontal.agents.init_from import trunk_tensors
from mjfrontal.agents.network import TableINet
from mjfrontal.agents.pose import PoseConfig, preprocess, save_pose_net
from mjfrontal.agents.weights import WeightsError
from mjfrontal.data import FaceSet
from mjfrontal.training import get_preset
from mjfrontal.training.cli import build_parser, overrides_of, recipe_name
from mjfrontal.training.dqn import train_dqn
from mjfrontal.training.recipes import get_recipe
from mjfrontal.training.trunk import checkpoint_folder, list_epochs, pose_trunk

pytestmark = pytest.mark.usefixtures("one_thread")
REPO = Path(__file__).resolve().parents[1]


def _pose_file(tmp_path):
    torch.manual_seed(3)
    net = TableINet(n_outputs=2)
    for bn in (m for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d)):  # non-trivial statistics
        bn.running_mean.uniform_(-0.2, 0.2)
        bn.running_var.uniform_(0.5, 2.0)
    return net.eval(), save_pose_net(net, tmp_path / "pose.safetensors")


def test_a_pose_trunk_computes_the_regressors_function_on_the_dqns_input(tmp_path):
    net, path = _pose_file(tmp_path)
    images = torch.randint(0, 256, (4, 64, 64, 3), dtype=torch.uint8)
    folded = TableINet(n_outputs=2)
    folded.load_state_dict(trunk_tensors(path))
    with torch.no_grad():  # the regressor on RGB / 255 - 0.5, its trunk on the agents' RGB / 255
        theirs = net(preprocess(images))
        mine = folded.eval()(images.permute(0, 3, 1, 2).float() / 255)
    torch.testing.assert_close(mine, theirs, rtol=1e-5, atol=1e-5)
    assert not torch.equal(trunk_tensors(path)["features.0.bias"], net.features[0].bias)


@pytest.mark.parametrize("freeze", ["convolutions", "trunk"])
def test_a_frozen_part_stays_and_the_rest_learns(tmp_path, billboard_faces, freeze):
    _, path = _pose_file(tmp_path)
    config = get_preset("smoke", init_from=str(path), freeze=freeze, total_steps=300, eval_every=300, eval_episodes=4)
    train_dqn(config, billboard_faces, tmp_path / "run", progress=False)
    start = trunk_tensors(path)
    first, end = (load_file(str(tmp_path / "run" / "weights" / f"step_{s:07d}.safetensors")) for s in (0, 300))
    fixed = ("features.",) if freeze == "convolutions" else ("features.", "head.0.", "head.2.")
    for name in start:
        if name.startswith(fixed):  # weights and batch norm statistics alike
            assert torch.equal(end[name], start[name]), name
        elif name.startswith(("head.0.", "head.2.")):
            assert torch.equal(first[name], start[name]) and not torch.equal(end[name], start[name]), name
    assert not torch.equal(end["head.4.weight"], first["head.4.weight"])  # the Q head learns either way


def test_the_same_run_trained_twice_is_the_same_bit_for_bit(tmp_path, billboard_faces):
    _, path = _pose_file(tmp_path)
    config = get_preset("smoke", init_from=str(path), total_steps=200, eval_every=200, eval_episodes=4)
    runs = [train_dqn(config, billboard_faces, tmp_path / f"run{i}", progress=False) for i in range(2)]
    assert runs[0]["table3"] == runs[1]["table3"]
    a, b = (load_file(str(tmp_path / f"run{i}" / "weights" / "step_0000200.safetensors")) for i in range(2))
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_bad_trunk_settings_are_refused_before_a_run_folder_is_written(tmp_path, billboard_faces):
    with pytest.raises(ValueError, match="freeze='trunk' with fused"):
        get_preset("smoke", freeze="trunk", fused=True)
    assert get_preset("paper", freeze="trunk").resolved().fused is False  # auto: off when frozen
    assert get_preset("smoke", freeze="convolutions").resolved().native is False
    with pytest.raises(ValueError, match="freeze='yes'"):
        get_preset("smoke", freeze="yes")
    not_weights = tmp_path / "notes.safetensors"
    not_weights.write_bytes(b"not a safetensors file")
    with pytest.raises(WeightsError, match="notes.safetensors"):
        train_dqn(get_preset("smoke", init_from=str(not_weights)), billboard_faces, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()
    args = build_parser().parse_args(["--recipe", "synthetic", "--init-from", "x.safetensors", "--freeze", "trunk"])
    config = get_recipe(recipe_name(args)).make_config(**overrides_of(args))
    assert config.init_from == "x.safetensors" and config.freeze == "trunk"


def _small_set(billboard_faces):
    """4 persons of the procedural heads, 2 of them trained on: a pose trunk epoch of a fraction of a second."""
    crops = np.ascontiguousarray(billboard_faces.crops[:8])
    return FaceSet(crops=crops, views=crops, source="4 procedural persons", train_persons=2)


CHILD = """
import sys, numpy as np, torch
from mjfrontal.agents.pose import PoseConfig
from mjfrontal.data import FaceSet
from mjfrontal.training.trunk import pose_trunk
torch.set_num_threads(1)
crops = np.load(sys.argv[1])
faces = FaceSet(crops=crops, views=crops, source="4 procedural persons", train_persons=2)
pose_trunk(faces, sys.argv[2], PoseConfig(epochs=int(sys.argv[3])), progress=False)
"""


def test_a_killed_pose_trunk_resumes_bit_for_bit(tmp_path, billboard_faces):
    faces, config = _small_set(billboard_faces), PoseConfig(epochs=6)
    reference = load_file(str(pose_trunk(faces, tmp_path / "ref" / "trunk.safetensors", config, progress=False)))
    assert not checkpoint_folder(tmp_path / "ref" / "trunk.safetensors").exists()  # removed once written
    np.save(tmp_path / "crops.npy", faces.crops)
    path = tmp_path / "run" / "trunk.safetensors"
    folder = checkpoint_folder(path)
    assert folder == tmp_path / "run" / "trunk"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path / "crops.npy"), str(path), "6"],
                             cwd=REPO, env=os.environ | {"OMP_NUM_THREADS": "1"})
    while not list_epochs(folder) and child.poll() is None:
        time.sleep(0.005)
    child.send_signal(signal.SIGKILL)  # a real kill, after the first epoch's checkpoint
    assert child.wait() == -signal.SIGKILL
    assert not path.exists() and list_epochs(folder), "the fit ended before it was killed"
    saved = tmp_path / "saved"
    shutil.copytree(folder, saved)

    def resumed() -> dict:
        return load_file(str(pose_trunk(faces, path, config, progress=False)))

    def same(tensors: dict) -> bool:
        return tensors.keys() == reference.keys() and all(torch.equal(tensors[k], reference[k]) for k in reference)

    assert same(resumed()) and not folder.exists()
    # the newest checkpoint damaged: named in a warning, the one before it (or none) used, the same trunk
    path.unlink()
    shutil.copytree(saved, folder)
    newest = list_epochs(folder)[-1] / "tensors.safetensors"
    data = bytearray(newest.read_bytes())
    data[-1] ^= 0xFF
    newest.write_bytes(bytes(data))
    with pytest.warns(RuntimeWarning, match="tensors.safetensors"):
        assert same(resumed())
    # checkpoints of another config or data set are refused, naming the field; resume=False starts again
    path.unlink()
    shutil.copytree(saved, folder)
    with pytest.raises(ValueError, match=r"config\.seed: 0 -> 5"):
        pose_trunk(faces, path, PoseConfig(epochs=6, seed=5), progress=False)
    other = FaceSet(crops=faces.crops[::-1].copy(), views=faces.crops, source=faces.source, train_persons=2)
    with pytest.raises(ValueError, match=r"data\.crops_sha256"):
        pose_trunk(other, path, config, progress=False)
    assert not path.exists()
    assert same(load_file(str(pose_trunk(faces, path, config, progress=False, resume=False))))
