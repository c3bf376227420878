"""`mjfrontal sweep --address` on a real multi-node Ray cluster: a head and a second node started with `ray start`
on this machine, each with one CPU, so the two trials run on different nodes. A trial equals `mjfrontal train`
with its seed, bit for bit; a node killed mid-trial (its raylet and every process under it, SIGKILL) loses the
trial's progress since its last checkpoint only: the sweep run again resumes it and it still equals."""
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from mjfrontal.training import list_checkpoints

pytest.importorskip("ray.tune", reason="the sweep extra (pip install 'mjfrontal[sweep]') is not installed")

REPO = Path(__file__).resolve().parents[1]
CI = os.environ.get("CI", "").lower() == "true"
FLAGS = ["--preset", "smoke", "--total-steps", "600", "--eval-every", "100", "--eval-episodes", "4",
         "--dataset", "synthetic", "--no-progress"]
SEEDS = (1, 2)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(temp: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.pop("MJFRONTAL_HPID", None)
    # every node imports this checkout's mjfrontal, as each node of a real cluster has the package installed, and
    # reads the cluster's one token (Ray's token authentication; a fresh machine has none in ~/.ray)
    return env | {"PYTHONPATH": str(REPO), "RAY_USAGE_STATS_ENABLED": "0", "OMP_NUM_THREADS": "1",
                  "RAY_AUTH_TOKEN_PATH": str(temp / "auth_token")}


def _processes() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, command line) of every process on this machine."""
    found = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            ppid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        found[int(proc.name)] = (ppid, cmd)
    return found


def _cluster_pids(temp: Path, only=None) -> set[int]:
    """The processes whose command line names the cluster's temp folder (or holds ``only``), and every process
    under them (the workers a raylet starts are renamed ray::...)."""
    procs = _processes()
    mine = {pid for pid, (_, cmd) in procs.items() if str(temp) in cmd and (only is None or only in cmd)}
    while more := {pid for pid, (ppid, _) in procs.items() if ppid in mine} - mine:
        mine |= more
    return mine


def _kill(pids: set[int], sig=signal.SIGKILL) -> None:
    for pid in pids:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


def _ray_start(temp: Path, *args) -> None:
    done = subprocess.run([str(Path(sys.executable).parent / "ray"), "start", "--num-cpus=1", f"--temp-dir={temp}",
                           "--disable-usage-stats", *args], env=_env(temp), capture_output=True, text=True, timeout=120)
    if done.returncode != 0:
        reason = f"ray start {' '.join(args)} failed: {done.stderr[-2000:]}"
        if CI:
            pytest.fail(reason + "; CI=true requires a local Ray cluster")
        pytest.skip(reason)


@pytest.fixture
def cluster():
    """A head node and a second node on this machine (its own temp folder and ports). Stopped by killing the
    processes it started, by their ids: `ray stop` would stop every Ray on the machine."""
    temp = Path(tempfile.mkdtemp(prefix="mjf-ray-", dir="/tmp"))  # short: Ray's socket paths must fit 107 bytes
    port = _free_port()
    (temp / "auth_token").write_text(secrets.token_hex(32))
    try:
        _ray_start(temp, "--head", f"--port={port}", "--include-dashboard=false", f"--dashboard-port={_free_port()}",
                   f"--ray-client-server-port={_free_port()}")
        _ray_start(temp, f"--address=127.0.0.1:{port}", f"--node-manager-port={(worker := _free_port())}")
        yield f"127.0.0.1:{port}", temp, f"--node_manager_port={worker}"
    finally:
        pids = _cluster_pids(temp)
        _kill(pids, signal.SIGTERM)
        deadline = time.monotonic() + 10
        while _cluster_pids(temp) and time.monotonic() < deadline:
            time.sleep(0.2)
        _kill(_cluster_pids(temp))
        shutil.rmtree(temp, ignore_errors=True)


def _sweep(address: str, temp: Path, out: Path, cache_dir: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mjfrontal.cli", "sweep", "--address", address, "--seed-list",
                             *map(str, SEEDS), "--out", str(out), "--cache-dir", str(cache_dir), *FLAGS[:-1]],
                            cwd=REPO, env=_env(temp), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _finished(trial: Path) -> bool:
    return (trial / "table3.csv").exists() and any(line.startswith("600,") for line in
                                                    (trial / "table3.csv").read_text().splitlines())


def _same_tensors(a: Path, b: Path) -> None:
    ta, tb = load_file(str(a)), load_file(str(b))
    assert ta.keys() == tb.keys() and all(torch.equal(ta[k], tb[k]) for k in ta), f"{a} != {b}"


def test_a_sweep_on_a_two_node_cluster_survives_a_killed_node(cluster, synthetic_faces, cache_dir, tmp_path):
    address, temp, worker_raylet = cluster
    out = tmp_path / "sweep"
    trials = [out / f"smoke-seed{s}" for s in SEEDS]
    sweep = _sweep(address, temp, out, cache_dir)  # the trials read the procedural heads in cache_dir
    deadline = time.monotonic() + 300
    while not all(list_checkpoints(t) and list_checkpoints(t)[-1].name >= "step_0000100" for t in trials):
        assert sweep.poll() is None and time.monotonic() < deadline, sweep.communicate()[0][-3000:]
        time.sleep(0.05)
    assert not any(map(_finished, trials))
    _kill(_cluster_pids(temp, only=worker_raylet))  # the second node, mid-trial: its raylet and its workers
    log = sweep.communicate(timeout=300)[0]
    assert sweep.returncode != 0 and "failed" in log, log[-3000:]
    killed = [t for t in trials if not _finished(t)]
    assert len(killed) == 1, log[-3000:]  # the trial on the head node went on to its end
    stopped_at = list_checkpoints(killed[0])[-1].name

    again = _sweep(address, temp, out, cache_dir)  # the head alone now: the finished trial read back, the other resumed
    log = again.communicate(timeout=300)[0]
    assert again.returncode == 0, log[-3000:]
    assert all(map(_finished, trials)) and stopped_at < "step_0000600"
    for seed, trial in zip(SEEDS, trials, strict=True):
        alone = tmp_path / f"train-seed{seed}"
        done = subprocess.run([sys.executable, "-m", "mjfrontal.cli", "train", "--seed", str(seed), "--out", str(alone),
                               "--cache-dir", str(cache_dir), *FLAGS], cwd=REPO, env=_env(temp), capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-3000:]
        assert (trial / "table3.csv").read_bytes() == (alone / "table3.csv").read_bytes(), trial
        for name in ("best.safetensors", *(f"weights/step_{s:07d}.safetensors" for s in range(0, 601, 100))):
            _same_tensors(trial / name, alone / name)
