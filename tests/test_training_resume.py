"""Resuming: a resumed run continues exactly where the uninterrupted one was, also after a SIGKILL."""
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from safetensors.torch import load_file

from mjfrontal.agents import fused
from mjfrontal.training import get_preset, list_checkpoints, train_dqn
from mjfrontal.training.checkpoint import FILES, read_state

REPO = Path(__file__).resolve().parents[1]


pytestmark = pytest.mark.usefixtures("one_thread")


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("speed", [
    {}, pytest.param({"fused": True, "td_thread": True}, id="fused",
                     marks=pytest.mark.skipif(not fused.available() and os.environ.get("CI") != "true", reason="no C++ compiler for the kernels"))])
def test_resumed_run_equals_uninterrupted(faces, tmp_path, speed):
    # float32, no target cache: bit-for-bit reproducible, so the two runs can be compared exactly
    config = get_preset("smoke", bf16=False, target_cache=False, torch_threads=1, **speed)
    whole = train_dqn(config, faces, tmp_path / "whole", progress=False)
    train_dqn(config.replace(total_steps=200), faces, tmp_path / "split", progress=False)
    split = train_dqn(config, faces, tmp_path / "split", resume=True, progress=False)

    for key in ("steps", "episodes", "updates", "epsilon", "table3"):
        assert split[key] == whole[key], key
    a, b = (read_state(Path(s["checkpoint"])) for s in (whole, split))
    for key in ("num_timesteps", "n_updates", "n_calls", "episodes", "exploration_rate", "env_rng",
                "action_space_rng", "np_global"):
        assert a[key] == b[key], key
    wa, wb = (load_file(str(Path(s["checkpoint"]) / "model.safetensors")) for s in (whole, split))
    assert all(np.array_equal(wa[k].numpy(), wb[k].numpy()) for k in wa)
    replay_a, replay_b = (Path(s["checkpoint"]) / "replay.npz" for s in (whole, split))
    with np.load(replay_a) as ra, np.load(replay_b) as rb:
        assert all(np.array_equal(ra[k], rb[k]) for k in ra.files)
    drop_speed = lambda rows: [{k: v for k, v in r.items() if k != "steps_per_s"} for r in rows]  # noqa: E731
    assert drop_speed(_rows(tmp_path / "split" / "log.csv")) == drop_speed(_rows(tmp_path / "whole" / "log.csv"))


def test_sigkill_then_resume(hpid_path, cache_dir, faces, tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, str(REPO / "training" / "train_dqn.py"), "--preset", "smoke", "--hpid", str(hpid_path),
           "--cache-dir", str(cache_dir), "--out", str(out), "--eval-every", "200", "--threads", "1",
           "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    first = out / "checkpoints" / "step_0000200"
    deadline = time.monotonic() + 120
    while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]

    # whatever the kill interrupted, a folder with a checkpoint's name is complete
    ckpts = list_checkpoints(out)
    assert ckpts and ckpts[-1].name == "step_0000200"
    for c in ckpts:
        assert sorted(p.name for p in c.iterdir()) == sorted(FILES)
        read_state(c)
    before = read_state(ckpts[-1])
    assert before["num_timesteps"] == before["n_calls"] == 200

    done = subprocess.run(cmd + ["--resume"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    config = get_preset("smoke")
    after = read_state(list_checkpoints(out)[-1])
    assert after["num_timesteps"] == after["n_calls"] == 400
    assert after["n_updates"] == 400 - config.learning_starts  # as many updates as an uninterrupted run
    assert after["exploration_rate"] == pytest.approx(config.epsilon(400))
    assert after["episodes"] == 8
    rows = _rows(out / "log.csv")
    assert [int(r["step"]) for r in rows] == list(range(50, 401, 50))  # no step logged twice or lost
    assert [float(r["epsilon"]) for r in rows] == pytest.approx([config.epsilon(int(r["step"])) for r in rows],
                                                                abs=1e-5)
    assert [int(r["step"]) for r in _rows(out / "table3.csv")] == [0, 200, 400]
    assert (out / "best.safetensors").is_file()
    assert not list((out / "checkpoints").glob(".tmp-*"))
    assert json.loads((out / "config.json").read_text())["preset"] == "smoke"
