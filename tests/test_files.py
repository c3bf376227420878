"""atomic_write: the new file appears whole or not at all; every file and folder mjfrontal writes has the
mode the user's umask gives (0644 and 0755 at the usual 022)."""
import os
import stat
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from mjfrontal.agents import TableINet
from mjfrontal.agents.qnet import save_qnet
from mjfrontal.data.cache import build_folder
from mjfrontal.files import atomic_write, umask
from mjfrontal.training import get_preset, train_dqn


def test_atomic_write_replaces_the_file_whole(tmp_path):
    out = tmp_path / "sub" / "report.json"
    with atomic_write(out) as tmp:
        assert tmp.parent == out.parent and tmp.name == ".report.json.tmp"
        tmp.write_text("first")
    with atomic_write(out) as tmp:
        tmp.write_text("second")
        assert out.read_text() == "first"  # not yet replaced while being written
    assert out.read_text() == "second"
    assert sorted(p.name for p in out.parent.iterdir()) == ["report.json"]


def test_atomic_write_leaves_the_old_file_on_an_error(tmp_path):
    out = tmp_path / "table.csv"
    out.write_text("old")
    with pytest.raises(RuntimeError, match="writer failed"):
        with atomic_write(out, suffix=".csv") as tmp:
            assert tmp.name == ".table.csv.tmp.csv"
            tmp.write_text("half")
            raise RuntimeError("writer failed")
    assert out.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


# ---- every output at the user's umask ------------------------------------------------------------------

@pytest.fixture(params=[0o022, 0o077, 0o002], ids=["022", "077", "002"])
def mask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def _modes(root) -> dict[str, int]:
    """Every path under ``root`` (``root`` itself included) and its permission bits."""
    found = {".": stat.S_IMODE(os.stat(root).st_mode)}
    for path in Path(root).rglob("*"):
        found[str(path.relative_to(root))] = stat.S_IMODE(os.lstat(path).st_mode)
    return found


def _expected(root, mask: int) -> dict[str, int]:
    return {name: (0o777 if (Path(root) / name).is_dir() else 0o666) & ~mask for name in _modes(root)}


def test_umask_is_read_without_changing_it(mask):
    assert umask() == mask and umask() == mask


def test_atomic_write_follows_the_umask_even_for_private_writers(mask, tmp_path):
    # safetensors writes its files 0600: what comes out of atomic_write is the umask's mode
    out = tmp_path / "out"  # (pytest's own tmp_path is 0700)
    path = save_qnet(TableINet(5), out / "weights" / "step_0000001.safetensors")
    with atomic_write(out / "r.json") as tmp:
        tmp.write_text("{}")
    assert _modes(out) == _expected(out, mask) and path.exists()


def test_a_cache_folder_follows_the_umask(mask, tmp_path):
    def fill(folder):  # tempfile.mkdtemp makes the folder 0700, safetensors the file 0600
        (folder / "sub").mkdir()
        save_file({"x": torch.zeros(3)}, str(folder / "sub" / "x.safetensors"))
        np.save(folder / "a.npy", np.arange(3))
        return {"what": "test"}

    build_folder(tmp_path / "entry", fill)
    assert _modes(tmp_path / "entry") == _expected(tmp_path / "entry", mask)


@pytest.mark.usefixtures("one_thread")
def test_a_training_run_folder_follows_the_umask(synthetic_faces, tmp_path):
    old = os.umask(0o022)
    try:
        config = get_preset("smoke", total_steps=100, eval_every=50, eval_episodes=2, torch_threads=1)
        train_dqn(config, synthetic_faces, tmp_path / "run", progress=False)
    finally:
        os.umask(old)
    modes = _modes(tmp_path / "run")
    assert any(name.startswith("checkpoints/step_") for name in modes)
    assert any(name.startswith("weights/step_") for name in modes) and "best.safetensors" in modes
    wrong = {name: oct(mode) for name, mode in modes.items() if mode != _expected(tmp_path / "run", 0o022)[name]}
    assert not wrong  # every file 0644, every folder 0755: weights, checkpoints, best, tables, TensorBoard
