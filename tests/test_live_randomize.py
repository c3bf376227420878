"""Domain randomisation of the live heads' render (the envs' ``look_strength``, train_continuous.py's
``--randomize``; mjfrontal.sim.look), on the procedural heads: deterministic per seed, different across seeds, off
by default, and a valid Gymnasium env."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from mjfrontal.envs.continuous import FrontalShotContinuousEnv
from mjfrontal.training.ppo import PPOConfig

START = {"series": 1, "tilt": 20.0, "pan": -35.0}
ACTIONS = np.array([[0.6, -0.4], [-1.0, 1.0], [0.2, 0.9]])


def _env(faces, **kwargs):
    return FrontalShotContinuousEnv(faces=faces, series=(0, 1), backend="mujoco", **kwargs)


def _episode(env, seed, options=START):
    """The observations of a reset, three steps and the next (unseeded) reset: a second episode's look."""
    obs = [env.reset(seed=seed, options=options)[0]]
    obs += [env.step(a)[0] for a in ACTIONS]
    obs.append(env.reset()[0])
    return np.stack(obs)


def test_same_seed_same_episode(synthetic_faces):
    with _env(synthetic_faces, look_strength=1.0) as a, _env(synthetic_faces, look_strength=1.0) as b:
        first, second = _episode(a, 7), _episode(b, 7)
        assert np.array_equal(first, second)
        assert np.array_equal(_episode(a, 7), first)  # and again in the same env, after other looks


def test_seeds_differ_and_the_start_is_the_plain_ones(synthetic_faces):
    with _env(synthetic_faces, look_strength=1.0) as env, _env(synthetic_faces) as plain:
        one, other = _episode(env, 7), _episode(env, 8)
        assert not np.array_equal(one[0], other[0])  # the same start pose, another look
        # the look is drawn after the start: a seed starts where the plain env starts
        for seed in (7, 8):
            assert env.reset(seed=seed)[1] == plain.reset(seed=seed)[1]
        # and it is more than noise: the mean frame differs from the plain one's
        shown = plain.reset(seed=7, options=START)[0]
        assert np.abs(one[0].astype(float).mean(axis=(0, 1)) - shown.mean(axis=(0, 1))).max() > 2


def test_off_by_default(synthetic_faces):
    with _env(synthetic_faces) as default, _env(synthetic_faces, look_strength=0.0) as zero, \
            _env(synthetic_faces, look_strength=False) as false, _env(synthetic_faces, look_strength=0.5) as half:
        assert default.look_strength == 0.0 and half.look_strength == 0.5
        plain = _episode(default, 3)
        assert np.array_equal(_episode(zero, 3), plain) and np.array_equal(_episode(false, 3), plain)
        # a look taken off again restores the plain head colours, wall and lamps bit for bit
        _episode(half, 3)
        half.backend.set_look(None)
        for env in (half, default):
            env.backend.reset(START["series"], START["tilt"], START["pan"])
        assert np.array_equal(half.backend.observation(), default.backend.observation())
        assert not np.array_equal(_episode(half, 3), plain)


def test_check_env(synthetic_faces):
    with _env(synthetic_faces, look_strength=1.0, max_episode_steps=5) as env:
        check_env(env, skip_render_check=True)


def test_checked(synthetic_faces, billboard_faces):
    with pytest.raises(ValueError, match=r"look_strength must be in \[0, 1\], got 1.5"):
        _env(synthetic_faces, look_strength=1.5)
    with pytest.raises(TypeError, match="look_strength must be a real number, got 'yes'"):
        _env(synthetic_faces, look_strength="yes")
    with pytest.raises(ValueError, match="needs backend='mujoco', a FaceSet with heads.*backend='lookup'"):
        FrontalShotContinuousEnv(faces=synthetic_faces, backend="lookup", look_strength=1.0)
    with pytest.raises(ValueError, match="a FaceSet with heads.*no heads"):
        _env(billboard_faces, look_strength=1.0)
    with pytest.raises(ValueError, match=r"look_strength=1.5 \(expected a finite number in \[0, 1\]\)"):
        PPOConfig(look_strength=1.5)


def _train(*args):
    script = Path(__file__).resolve().parents[1] / "training" / "train_continuous.py"
    return subprocess.run([sys.executable, str(script), "--no-progress", *args], capture_output=True, text=True,
                          env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}, timeout=600,
                          check=False)


def test_training_script_refuses_before_writing(tmp_path, synthetic_faces, cache_dir):
    out = tmp_path / "run"
    bad = _train("--randomize", "1.5", "--out", str(out))
    assert bad.returncode == 2 and ("train_continuous.py: error: argument --look-strength/--randomize: expected a "
                                    "finite number in [0, 1], got '1.5'") in bad.stderr
    lookup = _train("--randomize", "1", "--backend", "lookup", "--dataset", "synthetic", "--cache-dir",
                    str(cache_dir), "--out", str(out))
    assert lookup.returncode == 2 and "needs backend='mujoco'" in lookup.stderr and "backend='lookup'" in lookup.stderr
    assert not out.exists()
