"""The built-in default: procedural heads as the data set, and as live 3D heads in the flown scene."""
import subprocess
import sys

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from mjfrontal.data import load_faces
from mjfrontal.envs import FrontalShotContinuousEnv, FrontalShotEnv


def test_default_without_hpid_is_synthetic(synthetic_faces, cache_dir, monkeypatch):
    monkeypatch.delenv("MJFRONTAL_HPID", raising=False)
    faces = load_faces(cache_dir=cache_dir, progress=False)  # nothing configured: the procedural heads
    assert faces.source.startswith("synthetic heads") and faces.crops.shape == (30, 93, 64, 64, 3)
    assert faces.heads is not None and len(faces.heads) == 30
    np.testing.assert_array_equal(faces.crops, synthetic_faces.crops)  # the cached export, reused
    assert faces.splits()["test"] == tuple(range(20, 30))


def test_live_heads_are_seen_at_the_exact_pose(synthetic_faces):
    env = FrontalShotContinuousEnv(faces=synthetic_faces, backend="mujoco")
    assert env.backend.scene.live_heads is not None
    frames = {}
    for pan in (-90.0, 0.0, 3.0, 90.0):
        frames[pan], _ = env.reset(options={"series": 6, "tilt": 0.0, "pan": pan})
    # a few degrees change the live view (the billboard would show the same grid image at 0 and 3)
    assert np.abs(frames[3.0].astype(int) - frames[0.0]).mean() > 1.0
    # the two profiles are close to mirror images of each other, far from the frontal view
    mirror = np.abs(frames[90.0][:, ::-1].astype(int) - frames[-90.0]).mean()
    assert mirror < 0.5 * np.abs(frames[90.0].astype(int) - frames[0.0]).mean()
    other, _ = env.reset(options={"series": 20, "tilt": 0.0, "pan": 0.0})
    assert np.abs(other.astype(int) - frames[0.0]).mean() > 5.0  # another series is another person
    check_env(env)
    env.close()


def test_live_frontal_view_resembles_the_exported_crop(synthetic_faces):
    env = FrontalShotEnv(faces=synthetic_faces, backend="mujoco")
    obs, _ = env.reset(options={"series": 2, "tilt": 0, "pan": 0})
    err = {(t, p): np.abs(obs.astype(int) - synthetic_faces.crop(2, t, p)).mean() for t, p in
           ((0, 0), (0, 90), (0, -90), (60, 0), (-60, 0))}
    assert min(err, key=err.get) == (0, 0), err
    obs, _, _, _, info = env.step(4)
    assert info["pan"] == 15 and info["flight"]["settled"]
    env.close()


def test_evaluate_runs_on_the_default(cache_dir, tmp_path, monkeypatch):
    env = {"MJFRONTAL_CACHE": str(cache_dir), "PATH": "", "HOME": str(tmp_path)}
    out = subprocess.run([sys.executable, "-m", "mjfrontal.cli", "evaluate", "--agent", "oracle", "--episodes", "10",
                          "--json", str(tmp_path / "r.json")], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "| oracle | train | " in out.stdout and "| 0.00 | 0.00 |" in out.stdout


@pytest.mark.parametrize("args, message", [(["--persons", "0"], "persons must be an int in 1..99"),
                                           (["--persons", "3"], "cannot create the parent folder /proc/nowhere")])
def test_synth_hpid_bad_input(tmp_path, args, message):
    out = "/proc/nowhere/out" if "3" in args else str(tmp_path / "out")
    res = subprocess.run([sys.executable, "-m", "mjfrontal.cli", "synth-hpid", out, *args], capture_output=True,
                         text=True)
    assert res.returncode == 2 and message in res.stderr, res.stderr
