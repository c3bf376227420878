"""A run folder is always resumable or restartable: Ctrl-C or SIGTERM stops `mjfrontal train` with one line
saying how to go on (no traceback), and a folder whose run stopped before its first checkpoint starts again on
the same command instead of being stuck between "already holds a run" and "no checkpoint to resume from"; a full
disk is one line saying how to go on too."""
from __future__ import annotations

import errno
import os
import resource
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from mjfrontal.arguments import no_room
from mjfrontal.training import get_preset, train_dqn

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.usefixtures("one_thread")


def _env() -> dict:
    env = dict(os.environ)
    env.pop("MJFRONTAL_HPID", None)  # the procedural heads, whatever the machine has configured
    return env


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_stopped_run_says_how_to_resume_and_that_command_finishes_it(sig, synthetic_faces, cache_dir, tmp_path):
    out = tmp_path / "run"
    args = ["train", "--dataset", "synthetic", "--cache-dir", str(cache_dir), "--out", str(out), "--no-progress",
            "--preset", "smoke", "--total-steps", "400", "--eval-every", "200", "--eval-episodes", "40"]
    first = out / "checkpoints" / "step_0000000"  # written just before the first evaluation starts
    with open(tmp_path / "stopped.log", "w+") as log:
        proc = subprocess.Popen([sys.executable, "-m", "mjfrontal.cli", *args], cwd=REPO, env=_env(), stdout=log,
                                stderr=log)
        deadline = time.monotonic() + 600  # only so that a broken run cannot hang the suite
        while not first.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        proc.send_signal(sig)  # in the first evaluation
        proc.wait(timeout=300)
        log.seek(0)
        stderr = log.read()
    assert proc.returncode == 128 + sig and "Traceback" not in stderr, stderr[-3000:]
    resume = f"mjfrontal train {shlex.join([*args[1:], '--resume'])}"
    assert stderr.strip().splitlines()[-1] == (f"mjfrontal train: stopped by {sig.name}; {out} resumes from its last "
                                               f"checkpoint with: {resume}"), stderr[-3000:]
    done = subprocess.run([sys.executable, "-m", "mjfrontal.cli", *shlex.split(resume)[1:]], cwd=REPO, env=_env(),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    steps = [line.split(",")[0] for line in (out / "table3.csv").read_text().splitlines()[1:]]
    assert steps == ["0", "200", "400"]


def test_a_run_stopped_before_its_first_checkpoint_starts_again(synthetic_faces, tmp_path):
    config = get_preset("smoke", total_steps=100, torch_threads=1, eval_episodes=2)
    train_dqn(config, synthetic_faces, tmp_path / "alone", progress=False)
    run = tmp_path / "run"
    train_dqn(config, synthetic_faces, run, progress=False)
    # what a run stopped before its first checkpoint leaves: config.json, tables, weights, TensorBoard, no checkpoint
    shutil.rmtree(run / "checkpoints")
    (run / "table3.csv").write_text((run / "table3.csv").read_text() + "100,1,2")  # and a row cut short
    (run / "trunk.safetensors").write_bytes(b"the main job's first stage")  # not the run's: kept
    with pytest.raises(FileNotFoundError, match=r"no checkpoint to resume from in .*: the run stopped before its first "
                                                r"checkpoint; the same command without --resume starts it again"):
        train_dqn(config, synthetic_faces, run, resume=True, progress=False)
    with pytest.warns(RuntimeWarning, match="holds a run that stopped before its first checkpoint: starting it again"):
        train_dqn(config, synthetic_faces, run, progress=False)
    assert (run / "table3.csv").read_text() == (tmp_path / "alone" / "table3.csv").read_text()
    # the same tensors (the files' bytes differ: safetensors writes the metadata in a hash map's order)
    for name in ("best.safetensors", "weights/step_0000100.safetensors"):
        mine, alone = load_file(str(run / name)), load_file(str(tmp_path / "alone" / name))
        assert mine.keys() == alone.keys() and all(torch.equal(mine[k], alone[k]) for k in mine), name
    assert (run / "trunk.safetensors").read_bytes() == b"the main job's first stage"
    with pytest.raises(FileExistsError, match="already holds a run: resume it"):  # one with a checkpoint is kept
        train_dqn(config, synthetic_faces, run, progress=False)


def _file_size_limit(limit: int):
    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))


def test_a_full_disk_is_one_line_and_the_run_resumes(synthetic_faces, cache_dir, tmp_path):
    out = tmp_path / "run"
    args = ["train", "--dataset", "synthetic", "--cache-dir", str(cache_dir), "--out", str(out), "--no-progress",
            "--preset", "smoke", "--total-steps", "400", "--eval-every", "100", "--eval-episodes", "2"]
    # as a full disk: writes past 3 MB fail (ulimit -f); step 200's replay.npz is about 5 MB
    full = subprocess.run([sys.executable, "-m", "mjfrontal.cli", *args], cwd=REPO, env=_env(), capture_output=True,
                          text=True, timeout=600, preexec_fn=_file_size_limit(3_000_000))
    resume = f"mjfrontal train {shlex.join([*args[1:], '--resume'])}"
    assert full.returncode == 2 and "Traceback" not in full.stderr, full.stderr[-3000:]
    assert full.stderr.strip().splitlines()[-1] == (
        f"mjfrontal train: error: no room to write ([Errno {errno.EFBIG}] {os.strerror(errno.EFBIG)}); make room, "
        f"then: {out} resumes from its last checkpoint with: {resume}"), full.stderr[-3000:]
    done = subprocess.run([sys.executable, "-m", "mjfrontal.cli", *shlex.split(resume)[1:]], cwd=REPO, env=_env(),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    steps = [line.split(",")[0] for line in (out / "table3.csv").read_text().splitlines()[1:]]
    assert steps == ["0", "100", "200", "300", "400"]


def test_safetensors_on_a_full_disk_is_told_from_other_errors(tmp_path):
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, hard))
    try:
        with pytest.raises(SafetensorError) as caught:
            save_file({"w": torch.zeros(100_000)}, str(tmp_path / "w.safetensors"))
        with pytest.raises(OSError) as written:
            (tmp_path / "x.bin").write_bytes(bytes(200_000))
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    assert no_room(caught.value) and no_room(written.value)
    assert not no_room(SafetensorError("Error while deserializing header: os error 2"))
    assert not no_room(OSError(errno.ENOENT, "No such file or directory"))
