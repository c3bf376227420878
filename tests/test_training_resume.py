"""Resuming through the command line: `mjfrontal train`, killed with SIGKILL after a checkpoint and stopped
cleanly at another (--total-steps), then resumed, ends with the same run folder, bit for bit, as the same
command left alone. Each preset with its own defaults (bf16, the target cache, and for the paper preset the
fused kernels, the td thread and the C++ update, where the CPU and compiler have them), on the procedural
heads, with fewer steps and evaluation episodes so that it stays short.
"""
import csv
import dataclasses
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file

from mjfrontal.data.cache import META, seal
from mjfrontal.training import DQNConfig, get_preset, list_checkpoints, train_dqn
from mjfrontal.training.checkpoint import FILES, CheckpointError, load_checkpoint, read_state, save_checkpoint
from mjfrontal.training.cli import main as train_main
from mjfrontal.training.dqn import make_env, make_model

REPO = Path(__file__).resolve().parents[1]
CI = os.environ.get("CI", "").lower() == "true"

pytestmark = pytest.mark.usefixtures("one_thread")

# preset: its command-line flags, then the interruptions in order: SIGKILL once the checkpoint at that step is
# written, or a clean stop there (--total-steps); each followed by --resume with the full --total-steps.
RUNS = {
    "smoke": (["--total-steps", "600"], [("kill", 200), ("stop", 400)]),
    # the default preset's buffer (10,000 entries; a checkpoint holds the filled ones, 25 MB per 1,000) and first
    # update at step 1,001: few checkpoints, the kill after learning has started
    "default": (["--total-steps", "1300", "--eval-every", "550", "--eval-episodes", "3"],
                [("stop", 550), ("kill", 1100)]),
    "paper": (["--total-steps", "1000", "--eval-every", "300", "--eval-episodes", "3"], [("kill", 600), ("stop", 900)]),
}


def _command(out: Path, cache_dir: Path, *flags) -> list[str]:
    return [sys.executable, "-m", "mjfrontal.cli", "train", "--dataset", "synthetic", "--cache-dir", str(cache_dir),
            "--out", str(out), "--no-progress", *flags]


def _env() -> dict:
    env = dict(os.environ)
    env.pop("MJFRONTAL_HPID", None)  # the procedural heads, whatever the machine has configured
    return env


def _train(out: Path, cache_dir: Path, *flags) -> None:
    done = subprocess.run(_command(out, cache_dir, *flags), cwd=REPO, env=_env(), capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]


def _kill_after(out: Path, cache_dir: Path, step: int, *flags) -> None:
    """Run the command and SIGKILL it once its checkpoint at ``step`` is complete (the folder has its name)."""
    ckpt = out / "checkpoints" / f"step_{step:07d}"
    out.mkdir(parents=True, exist_ok=True)
    with open(out.parent / f"{out.name}-killed-{step}.log", "w+") as log:
        proc = subprocess.Popen(_command(out, cache_dir, *flags), cwd=REPO, env=_env(), stdout=log, stderr=log)
        deadline = time.monotonic() + 600  # only so that a broken run cannot hang the suite
        while not ckpt.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        log.seek(0)
        assert proc.returncode == -signal.SIGKILL and ckpt.exists(), log.read()[-3000:]


def _with_total(flags: list[str], steps: int | None):
    """``flags`` with ``--total-steps steps`` (None: the value it has)."""
    i = flags.index("--total-steps") + 1
    return flags[i] if steps is None else [*flags[:i], str(steps), *flags[i + 1:]]


def _rows(path: Path, drop=()) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(f)]


def _metadata(path: Path) -> dict:
    with safe_open(str(path), "pt") as f:
        return f.metadata()


def _assert_same_tensors(a: Path, b: Path) -> None:
    """The same tensors, bit for bit, and metadata (the files' bytes may not be: safetensors writes the metadata
    in a hash map's order, which changes from process to process)."""
    assert _metadata(a) == _metadata(b), a.name
    ta, tb = load_file(str(a)), load_file(str(b))
    assert sorted(ta) == sorted(tb), a.name
    for k in ta:
        assert ta[k].dtype == tb[k].dtype and ta[k].shape == tb[k].shape, f"{a.name} {k}"
        diff = (ta[k].double() - tb[k].double()).abs().max().item() if ta[k].numel() else 0.0
        assert diff == 0 and ta[k].numpy().tobytes() == tb[k].numpy().tobytes(), f"{a}: {k} differs by {diff}"


def _assert_same_run(whole: Path, resumed: Path, stopped_at: int) -> None:
    """Everything a run folder holds, bit for bit, but the wall-clock speed in log.csv (and tb/'s times)."""
    assert json.loads((resumed / "config.json").read_text()) == json.loads((whole / "config.json").read_text())
    # weights at every checkpoint: the first one that differs tells which interruption broke it
    names = sorted(p.name for p in (whole / "weights").iterdir())
    assert sorted(p.name for p in (resumed / "weights").iterdir()) == names
    for name in names:
        _assert_same_tensors(whole / "weights" / name, resumed / "weights" / name)
    _assert_same_tensors(whole / "best.safetensors", resumed / "best.safetensors")
    assert (resumed / "table3.csv").read_bytes() == (whole / "table3.csv").read_bytes()
    assert _rows(resumed / "log.csv", drop=("steps_per_s",)) == _rows(whole / "log.csv", drop=("steps_per_s",))

    ckpts = [p.name for p in list_checkpoints(whole)]
    assert [p.name for p in list_checkpoints(resumed)] == ckpts
    for name in ckpts:
        a, b = whole / "checkpoints" / name, resumed / "checkpoints" / name
        assert sorted(p.name for p in b.iterdir()) == sorted((*FILES, META))
        sa, sb = read_state(a), read_state(b)  # counters, exploration rate, RNG states, config
        if name == f"step_{stopped_at:07d}":  # written by the shorter command: its config, its schedule's
            for key in ("config", "progress_remaining", "exploration_rate"):  # (the resume recomputes them)
                sa.pop(key), sb.pop(key)
        assert sa == sb, name
        for f in ("model.safetensors", "optimizer.safetensors"):
            _assert_same_tensors(a / f, b / f)
        with np.load(a / "replay.npz") as ra, np.load(b / "replay.npz") as rb:
            assert sorted(rb.files) == sorted(ra.files)
            for k in ra.files:  # the buffer, its position and full flag, the target cache, the RNG keys
                assert ra[k].dtype == rb[k].dtype and np.array_equal(ra[k], rb[k]), f"{name}/replay.npz: {k}"
    assert not list((resumed / "checkpoints").glob(".tmp-*"))


@pytest.mark.parametrize("preset", sorted(RUNS))
def test_killed_and_stopped_runs_resume_bit_for_bit(preset, synthetic_faces, cache_dir, tmp_path):
    flags, interruptions = RUNS[preset]
    flags = ["--preset", preset, *flags]
    total = int(_with_total(flags, None))
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    _train(whole, cache_dir, *flags)

    command = flags  # the first run is the command as a user runs it, then the resumes
    for kind, step in interruptions:
        if kind == "kill":
            _kill_after(resumed, cache_dir, step, *command)
            ckpts = list_checkpoints(resumed)
            assert ckpts[-1].name == f"step_{step:07d}"
            for c in ckpts:  # whatever the kill interrupted, a folder with a checkpoint's name is complete
                assert sorted(p.name for p in c.iterdir()) == sorted((*FILES, META))
                read_state(c)
        else:
            _train(resumed, cache_dir, *_with_total(command, step))  # the same, with --total-steps step
            assert read_state(list_checkpoints(resumed)[-1])["num_timesteps"] == step
        command = ["--resume", "--total-steps", str(total)]
    _train(resumed, cache_dir, *command)

    config = json.loads((whole / "config.json").read_text())
    assert config["preset"] == preset and config["total_steps"] == total
    assert config["target_cache"]  # every preset's buffer is at most 16 target intervals
    if preset == "paper" and CI:  # the fused kernels and the C++ update must build on CI
        assert config["fused"] and config["native"] and config["td_thread"]
    state = read_state(list_checkpoints(whole)[-1])
    assert state["num_timesteps"] == state["n_calls"] == total
    assert state["n_updates"] == total - config["learning_starts"]
    assert [int(r["step"]) for r in _rows(whole / "log.csv")] == list(range(50, total + 1, 50))
    _assert_same_run(whole, resumed, stopped_at=next(step for kind, step in interruptions if kind == "stop"))


def _reseal(ckpt: Path) -> None:
    """Record a checkpoint's rewritten files in its meta.json (its checksums)."""
    seal(ckpt, json.loads((ckpt / "meta.json").read_text())["meta"])


def test_target_cache_saved_and_restored(synthetic_faces, tmp_path):
    """The target-value cache and its validity come back exactly; a cache that does not fit is named."""
    config = get_preset("smoke").resolved()
    envs = [make_env(config, synthetic_faces) for _ in range(2)]
    try:
        saved, loaded = (make_model(config, env) for env in envs)
        assert saved.target_cache
        rng = np.random.default_rng(0)
        filled = saved.replay_buffer.pos = saved.replay_buffer.buffer_size // 2  # entries past pos: never cached
        saved._tq[:filled] = torch.from_numpy(rng.standard_normal((filled, saved._tq.shape[1]), dtype=np.float32))
        saved._tq_valid[:filled] = rng.random(filled) < 0.5
        ckpt = save_checkpoint(saved, tmp_path, config.to_dict())
        load_checkpoint(loaded, ckpt)
        assert np.array_equal(loaded._tq.numpy(), saved._tq.numpy())
        assert np.array_equal(loaded._tq_valid, saved._tq_valid) and loaded._tq_valid.any()

        with np.load(ckpt / "replay.npz") as data:
            arrays = {k: data[k] for k in data.files}
        arrays["target_q"] = arrays["target_q"][:10]
        np.savez(ckpt / "replay.npz", **arrays)
        _reseal(ckpt)  # past the checksums (a hand that edits it re-seals it too): the shape check names it
        with pytest.raises(CheckpointError, match=f"{ckpt / 'replay.npz'}: target_q is \\(10, 5\\)"):
            load_checkpoint(loaded, ckpt)
    finally:
        for env in envs:
            env.close()



def test_replay_npz_holds_only_the_filled_entries(synthetic_faces, tmp_path):
    """An early checkpoint of a large buffer writes what was filled, not the buffer's capacity; a replay.npz of
    the whole capacity (as earlier checkpoints wrote it) still resumes to the same buffer."""
    config = get_preset("smoke", total_steps=100, eval_every=100, eval_episodes=2, buffer_size=5000)
    train_dqn(config, synthetic_faces, tmp_path, progress=False)
    ckpt = list_checkpoints(tmp_path)[-1]
    env = make_env(config, synthetic_faces)
    try:
        model = make_model(config.resolved(), env)
        capacity = model.replay_buffer.buffer_size
        assert capacity == 5000
        with np.load(ckpt / "replay.npz", allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        assert int(arrays["pos"]) == 100 and not arrays["full"]
        for name in ("observations", "next_observations", "rewards", "target_q", "target_q_valid"):
            assert len(arrays[name]) == 100, name
        load_checkpoint(model, ckpt)
        filled = {name: getattr(model.replay_buffer, name).copy() for name in ("observations", "rewards")}
        assert filled["observations"][:100].any() and not filled["observations"][100:].any()

        def whole(a):
            out = np.zeros((capacity,) + a.shape[1:], a.dtype)
            out[:len(a)] = a
            return out
        np.savez(ckpt / "replay.npz", **{k: whole(v) if v.ndim and len(v) == 100 else v for k, v in arrays.items()})
        _reseal(ckpt)
        model.replay_buffer.observations[:] = 7
        load_checkpoint(model, ckpt)
        for name, a in filled.items():
            assert np.array_equal(getattr(model.replay_buffer, name), a), name
    finally:
        env.close()


def test_a_checkpoint_inside_an_episode_warns(synthetic_faces, tmp_path):
    config = get_preset("smoke", total_steps=75, eval_every=75, eval_episodes=2)  # episodes are 50 steps
    train_dqn(config, synthetic_faces, tmp_path, progress=False)
    with pytest.warns(UserWarning, match=re.escape(f"{tmp_path / 'checkpoints' / 'step_0000075'}: step 75 is inside")):
        summary = train_dqn(config.replace(total_steps=100), synthetic_faces, tmp_path, resume=True, progress=False)
    assert summary["steps"] == 100


# A run resumes only on the data set and config its checkpoints recorded, and refuses whatever state.json
# holds that no run writes, naming the field and the file.

SHORT = dict(total_steps=100, eval_every=50, eval_episodes=2, torch_threads=1)


@pytest.fixture(scope="module")
def short_run(synthetic_faces, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("short") / "run"
    train_dqn(get_preset("smoke", **SHORT), synthetic_faces, out, progress=False)
    return out


def _copy_run(short_run: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(short_run, out)
    return out


def test_the_run_records_its_data_set_and_resumes_on_it_alone(short_run, synthetic_faces, billboard_faces, tmp_path):
    out = _copy_run(short_run, tmp_path)
    config = get_preset("smoke", **SHORT).replace(total_steps=150)
    recorded = json.loads((out / "data.json").read_text())
    assert recorded == {"train": synthetic_faces.fingerprint(), "real": None}
    assert recorded["train"]["persons"] == 15 and len(recorded["train"]["crops_sha256"]) == 64
    assert read_state(list_checkpoints(out)[-1])["data"] == recorded  # sealed in every checkpoint
    changed = synthetic_faces.crops.copy()
    changed[3, 40, 10, 10, 0] ^= 1  # one value of one image: another copy of the "same" set
    for faces, field in ((dataclasses.replace(synthetic_faces, crops=changed), "train.crops_sha256"),
                         (billboard_faces, "train.heads_sha256")):
        with pytest.raises(ValueError, match=rf"cannot resume {re.escape(str(out))} on another data set .*{field}"):
            train_dqn(config, faces, out, resume=True, progress=False)
    with pytest.raises(ValueError, match=r"real: None -> \{"):
        train_dqn(config, synthetic_faces, out, resume=True, progress=False, real_faces=billboard_faces)
    moved = dataclasses.replace(synthetic_faces, source="/elsewhere/the same heads")
    with pytest.warns(RuntimeWarning, match="the same images under another name .*train.source"):
        assert train_dqn(config, moved, out, resume=True, progress=False)["steps"] == 150


def test_resume_on_another_dataset_is_refused_on_the_command_line(synthetic_hpid, cache_dir, tmp_path):
    out = tmp_path / "run"
    flags = ["--recipe", "default", "--total-steps", "50", "--eval-every", "50", "--eval-episodes", "2"]
    _train(out, cache_dir, *flags)  # (_command's --dataset synthetic)
    hpid = [c for c in _command(out, cache_dir, *flags, "--resume", "--total-steps", "100")]
    hpid[hpid.index("synthetic")] = "hpid"
    done = subprocess.run([*hpid, "--hpid", str(synthetic_hpid)], cwd=REPO, env=_env(), capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 2 and "on another data set" in done.stderr and "train.heads_sha256" in done.stderr
    assert "Traceback" not in done.stderr and len(list_checkpoints(out)) == 2


def test_a_hand_edited_config_is_refused_naming_the_field(short_run, synthetic_faces, tmp_path, capsys):
    out = _copy_run(short_run, tmp_path)
    config = json.loads((out / "config.json").read_text())
    config["gamma"] = 0.9
    (out / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match=re.escape(f"{out / 'config.json'} (edited by hand?) differs from the config "
                                                   "its checkpoint step_0000100 recorded (gamma: 0.95 -> 0.9)")):
        train_dqn(DQNConfig.from_dict(config), synthetic_faces, out, resume=True, progress=False)
    assert train_main(["--resume", "--out", str(out), "--no-progress", "--dataset", "synthetic"]) == 2
    assert "gamma: 0.95 -> 0.9" in capsys.readouterr().err
    config["gamma"] = 0.95
    config["total_steps"] = 150  # a setting a resume may change, by hand as on the command line
    (out / "config.json").write_text(json.dumps(config))
    assert train_dqn(DQNConfig.from_dict(config), synthetic_faces, out, resume=True, progress=False)["steps"] == 150


def _edit_state(ckpt: Path, **changes) -> None:
    state = json.loads((ckpt / "state.json").read_text())
    state.update(changes)
    (ckpt / "state.json").write_text(json.dumps(state))
    _reseal(ckpt)  # past the checksums, as a hostile hand would


@pytest.mark.parametrize("changes, message", [
    ({"train_stats": "garbage"}, "train_stats='garbage' (expected null or a list of finite numbers)"),
    ({"train_stats": [1.0, 2.0]}, "train_stats holds 2 numbers, expected 3"),
    ({"n_updates": -3}, "n_updates=-3 (expected a count)"),
    ({"exploration_rate": None}, "exploration_rate=None (expected a finite number)"),
    ({"np_global": {"pos": "x"}}, "np_global="),
    ({"env_rng": {"bit_generator": "PCG64", "state": 7}}, "env_rng is not a random-number state"),
    ({"env_start": {"series": 999, "tilt": 0, "pan": 0}}, "env_start"),
], ids=["stats-garbage", "stats-length", "count", "rate", "np-global", "env-rng", "env-start"])
def test_damaged_state_fields_are_a_checkpoint_error_offering_the_intact_one(short_run, synthetic_faces, tmp_path,
                                                                            changes, message):
    out = _copy_run(short_run, tmp_path)
    older, latest = list_checkpoints(out)
    _edit_state(latest, **changes)
    with pytest.raises(CheckpointError, match=re.escape(f"{latest / 'state.json'}: ") + ".*" + re.escape(message)
                       + ".*" + re.escape(f"; {older} is intact: move {latest} away to resume from it")):
        train_dqn(get_preset("smoke", **SHORT), synthetic_faces, out, resume=True, progress=False)
