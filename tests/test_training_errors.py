"""Bad inputs to training and to the weights loader fail with errors that name the preset, folder or file."""
import shutil

import pytest
import torch

from mjfrontal.agents.network import TableINet
from mjfrontal.training import CheckpointError, WeightsError, get_preset, load_qnet, save_qnet, train_dqn
from mjfrontal.training.checkpoint import load_checkpoint
from mjfrontal.training.cli import build_parser, main
from mjfrontal.training.dqn import make_env, make_model

pytestmark = pytest.mark.usefixtures("one_thread")


def test_unknown_preset(capsys):
    with pytest.raises(ValueError, match="unknown preset 'nope'.*paper"):
        get_preset("nope")
    with pytest.raises(SystemExit) as exc:
        main(["--preset", "nope"])
    assert exc.value.code == 2 and "invalid choice: 'nope'" in capsys.readouterr().err


def test_parser_is_reusable():
    args = build_parser().parse_args(["--preset", "paper", "--total-steps", "10", "--resume", "--out", "x"])
    assert (args.recipe, args.total_steps, args.resume, args.out) == ("paper", 10, True, "x")


def test_resume_without_a_run(synthetic_faces, tmp_path, capsys):
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "config.json")):
        train_dqn(get_preset("smoke"), synthetic_faces, tmp_path, resume=True, progress=False)
    assert main(["--resume", "--out", str(tmp_path / "none"), "--no-progress"]) == 2
    assert str(tmp_path / "none" / "config.json") in capsys.readouterr().err


def test_resume_without_checkpoint_and_reuse_of_a_run(synthetic_faces, tmp_path):
    config = get_preset("smoke", total_steps=100, torch_threads=1, eval_episodes=2)
    train_dqn(config, synthetic_faces, tmp_path, progress=False)
    with pytest.raises(FileExistsError, match="already holds a run"):
        train_dqn(config, synthetic_faces, tmp_path, progress=False)
    with pytest.raises(ValueError, match="seed: 0 -> 5"):
        train_dqn(config.replace(seed=5), synthetic_faces, tmp_path, resume=True, progress=False)
    shutil.rmtree(tmp_path / "checkpoints")
    with pytest.raises(FileNotFoundError, match=f"no checkpoint to resume from in {tmp_path / 'checkpoints'}"):
        train_dqn(config, synthetic_faces, tmp_path, resume=True, progress=False)


def test_corrupted_weights_are_named(tmp_path):
    good = save_qnet(TableINet(), tmp_path / "good.safetensors", step="0")
    assert load_qnet(good).act(torch.zeros(64, 64, 3, dtype=torch.uint8).numpy(), {}) in range(5)

    garbage = tmp_path / "garbage.safetensors"
    garbage.write_bytes(b"not a safetensors file" * 10)
    with pytest.raises(WeightsError, match=f"{garbage}: not a readable safetensors file"):
        load_qnet(garbage)
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(good.read_bytes()[:-100])
    with pytest.raises(WeightsError, match=str(cut)):
        load_qnet(cut)
    from safetensors.torch import save_file

    foreign = tmp_path / "foreign.safetensors"
    save_file({"w": torch.zeros(2)}, str(foreign))
    with pytest.raises(WeightsError, match=f"{foreign}: not a mjfrontal Q-network"):
        load_qnet(foreign)
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "missing.safetensors")):
        load_qnet(tmp_path / "missing.safetensors")


def test_corrupted_checkpoint_is_named(synthetic_faces, tmp_path):
    config = get_preset("smoke", total_steps=100, torch_threads=1, eval_episodes=2)
    summary = train_dqn(config, synthetic_faces, tmp_path, progress=False)
    ckpt = tmp_path / "checkpoints" / "step_0000100"
    assert summary["checkpoint"] == str(ckpt)
    (ckpt / "model.safetensors").write_bytes(b"\x00" * 64)
    env = make_env(config.resolved(), synthetic_faces)
    try:
        with pytest.raises(CheckpointError, match=str(ckpt / "model.safetensors")):
            load_checkpoint(make_model(config.resolved(), env), ckpt)
    finally:
        env.close()
    (ckpt / "replay.npz").unlink()
    with pytest.raises(CheckpointError, match=f"{ckpt} is incomplete: missing replay.npz"):
        train_dqn(config, synthetic_faces, tmp_path, resume=True, progress=False)
