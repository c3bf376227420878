"""The envs flown and rendered by MuJoCo: long random runs, determinism, vector envs, GL backends (on the
procedural heads' crops, shown on the billboard as the HPID's are)."""
import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import SubprocVecEnv

import mjfrontal  # noqa: F401
from mjfrontal.envs import FrontalShotContinuousEnv, FrontalShotEnv

SPHERE_TOL = 0.05  # m: "a few centimetres"


@pytest.mark.parametrize("env_cls", [FrontalShotEnv, FrontalShotContinuousEnv])
def test_ten_thousand_random_actions(billboard_faces, env_cls):
    env = env_cls(faces=billboard_faces, backend="mujoco")
    env.action_space.seed(0)
    env.reset(seed=0)
    worst, steps = 0.0, 0
    for _ in range(10_000):
        obs, reward, _, truncated, info = env.step(env.action_space.sample())
        flight = info["flight"]
        assert np.isfinite(reward) and np.isfinite([info["tilt"], info["pan"]]).all()
        assert flight["warnings"] == 0 and not flight["collided"], flight
        worst = max(worst, flight["max_sphere_dev"])
        steps += 1
        if truncated:
            env.reset()
    assert worst < SPHERE_TOL, worst
    assert np.isfinite(env.backend.data.qpos).all() and np.isfinite(env.backend.data.qvel).all()
    env.close()


@pytest.mark.parametrize("env_cls", [FrontalShotEnv, FrontalShotContinuousEnv])
def test_same_seed_bit_identical(billboard_faces, env_cls):
    def run():
        env = env_cls(faces=billboard_faces, backend="mujoco")
        env.action_space.seed(11)
        obs, _ = env.reset(seed=11)
        out = [obs.tobytes()]
        for _ in range(60):
            obs, r, _, trunc, info = env.step(env.action_space.sample())
            out.append((obs.tobytes(), r, info["flight"]["settle_time"]))
            if trunc:
                out.append(env.reset()[0].tobytes())
        env.close()
        return out
    assert run() == run()


def test_discrete_flown_matches_the_mdp(billboard_faces):
    env = FrontalShotEnv(faces=billboard_faces, backend="mujoco", render_mode="rgb_array")
    obs, info = env.reset(options={"series": 21, "tilt": 30, "pan": -60})
    assert np.abs(obs.astype(int) - billboard_faces.crop(21, 30, -60)).mean() < 0.5
    for action, pose in ((1, (15, -60)), (4, (15, -45)), (4, (15, -30)), (1, (0, -30)), (0, (0, -30))):
        obs, _, _, _, info = env.step(action)
        assert (info["tilt"], info["pan"]) == pose
        flown = env.backend.pose()
        assert abs(flown[0] - pose[0]) < 0.5 and abs(flown[1] - pose[1]) < 0.5
        assert info["flight"]["settled"] and info["flight"]["settle_time"] > 0 or action == 0
        assert np.abs(obs.astype(int) - billboard_faces.crop(21, *pose)).mean() < 0.5
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[1] > frame.shape[0] and frame.dtype == np.uint8
    env.close()


def _make(hpid, cache):
    def thunk():
        import mjfrontal  # noqa: F401,F811  (registers the ids in the worker)
        return gym.make("mjfrontal/FrontalShot-v0", hpid=hpid, cache_dir=cache, backend="mujoco")
    return thunk


def test_subprocess_vector_envs_render(synthetic_hpid, cache_dir, billboard_faces):
    # one GL context per worker process: spawn, so no worker inherits the parent's context
    venv = SubprocVecEnv([_make(str(synthetic_hpid), str(cache_dir))] * 2, start_method="spawn")
    venv.seed(5)
    obs = venv.reset()
    assert obs.shape == (2, 64, 64, 3)
    for _ in range(5):
        obs, _, _, infos = venv.step(np.array([4, 1]))
    venv.close()
    for o, info in zip(obs, infos, strict=True):
        assert np.abs(o.astype(int) - billboard_faces.crop(info["series"], info["tilt"], info["pan"])).mean() < 0.5

    genv = gym.make_vec("mjfrontal/FrontalShotContinuous-v0", num_envs=2, vectorization_mode="async",
                        vector_kwargs={"context": "spawn"}, hpid=str(synthetic_hpid), cache_dir=str(cache_dir))
    obs, _ = genv.reset(seed=1)
    obs, rewards, *_ = genv.step(np.zeros((2, 2), np.float32))
    assert obs.shape == (2, 64, 64, 3) and obs.std() > 5 and np.isfinite(rewards).all()
    genv.close()


_GL_PROBE = """
import json, sys, numpy as np
from mjfrontal.data import load_hpid
from mjfrontal.envs import FrontalShotEnv
env = FrontalShotEnv(faces=load_hpid(sys.argv[1], cache_dir=sys.argv[2], progress=False), backend="mujoco")
obs, _ = env.reset(options={"series": 7, "tilt": -15, "pan": 45})
env.close()
import os
print("RESULT " + json.dumps({"gl": os.environ["MUJOCO_GL"], "obs": obs.tolist()}))
"""


@pytest.mark.parametrize("gl", ["egl", "osmesa"])
def test_gl_backends_render_the_same_face(synthetic_hpid, cache_dir, billboard_faces, gl, request):
    if gl == "osmesa":
        request.getfixturevalue("need_osmesa")
    env = {**os.environ, "MUJOCO_GL": gl, "PYOPENGL_PLATFORM": gl}
    out = subprocess.run([sys.executable, "-c", _GL_PROBE, str(synthetic_hpid), str(cache_dir)], env=env,
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(next(line for line in out.stdout.splitlines() if line.startswith("RESULT "))[7:])
    assert result["gl"] == gl
    assert np.abs(np.asarray(result["obs"]) - billboard_faces.crop(7, -15, 45)).mean() < 0.5


def test_rendered_observation_is_the_crop_at_every_grid_pose(billboard_faces):
    """Faithfulness over every (series, grid pose) of a whole data set: the drone settled there sees the crop."""
    from mjfrontal.data import PANS, TILTS
    from mjfrontal.sim import MujocoBackend

    with MujocoBackend(billboard_faces.grid) as backend:
        worst = 0.0
        for series in range(billboard_faces.n_series):
            for ti, tilt in enumerate(TILTS):
                for pi, pan in enumerate(PANS):
                    backend.reset(series, tilt, pan)
                    mad = np.abs(backend.observation().astype(np.int16) - billboard_faces.grid[series, ti, pi]).mean()
                    worst = max(worst, mad)
    assert worst < 0.5, worst
