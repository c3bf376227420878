"""The paper's MDP as a Gymnasium env, on both backends (the procedural heads: the flown scene shows their crops
on the billboard, as it shows the HPID's)."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import mjfrontal  # noqa: F401  (registers the ids)
from mjfrontal.envs import FrontalShotEnv


@pytest.fixture(params=["lookup", "mujoco"])
def env(request, billboard_faces):
    env = FrontalShotEnv(faces=billboard_faces, backend=request.param, render_mode="rgb_array")
    yield env
    env.close()


def assert_face(env, obs, expected):
    """The lookup backend replays the crop exactly; the flown one renders it (mean abs difference < 0.5)."""
    if env.backend_name == "lookup":
        np.testing.assert_array_equal(obs, expected)
    else:
        assert np.abs(obs.astype(int) - expected).mean() < 0.5


@pytest.mark.parametrize("backend", ["lookup", "mujoco"])
def test_env_checkers_pass(synthetic_hpid, cache_dir, backend):
    env = gym.make("mjfrontal/FrontalShot-v0", hpid=str(synthetic_hpid), cache_dir=str(cache_dir), backend=backend,
                   render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    sb3_check_env(env.unwrapped, warn=True)


def test_registered_id(synthetic_hpid, cache_dir):
    env = gym.make("mjfrontal/FrontalShot-v0", hpid=str(synthetic_hpid), cache_dir=str(cache_dir))
    obs, info = env.reset(seed=3)
    assert obs.shape == (64, 64, 3) and obs.dtype == np.uint8
    assert set(info) >= {"tilt", "pan", "error", "series", "subject"}
    assert env.unwrapped.backend_name == "mujoco"  # the default
    env.close()


def test_actions_move_the_authors_way(env, billboard_faces):
    obs, info = env.reset(options={"series": 4, "tilt": 0, "pan": 0})
    assert (info["tilt"], info["pan"], info["subject"]) == (0, 0, 3)
    assert_face(env, obs, billboard_faces.crop(4, 0, 0))
    expected = [(1, (-15, 0)), (1, (-30, 0)), (2, (-15, 0)), (2, (0, 0)), (2, (15, 0)), (3, (15, -15)), (4, (15, 0)),
                (4, (15, 15)), (0, (15, 15))]
    for action, pose in expected:
        obs, _, terminated, truncated, info = env.step(action)
        assert (info["tilt"], info["pan"]) == pose and not terminated
        assert_face(env, obs, billboard_faces.crop(4, *pose))


def test_grid_ends_hold(env):
    env.reset(options={"series": 0, "tilt": -60, "pan": 90})
    _, _, _, _, info = env.step(1)
    assert (info["tilt"], info["pan"]) == (-60, 90)
    _, _, _, _, info = env.step(4)
    assert (info["tilt"], info["pan"]) == (-60, 90)


def test_truncation_not_termination(billboard_faces):
    env = FrontalShotEnv(faces=billboard_faces, backend="lookup", max_episode_steps=20)
    env.reset(seed=0)
    flags = [env.step(0)[2:4] for _ in range(20)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


def test_same_seed_same_episode(billboard_faces):
    def episode(seed):
        env = FrontalShotEnv(faces=billboard_faces, backend="lookup")
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        out = [(obs.tobytes(), info["series"], info["tilt"], info["pan"])]
        for _ in range(50):
            obs, r, _, _, info = env.step(env.action_space.sample())
            out.append((obs.tobytes(), r, info["tilt"], info["pan"]))
        return out
    assert episode(7) == episode(7)
    assert episode(7) != episode(8)


def test_default_starts_stay_in_split(billboard_faces):
    env = FrontalShotEnv(faces=billboard_faces, backend="lookup", split="test")
    env.reset(seed=1)
    assert {env.reset()[1]["series"] for _ in range(200)} == set(range(20, 30))


def test_bad_options_and_arguments(env, billboard_faces):
    with pytest.raises(ValueError, match="'tilt' must be one of the grid values"):
        env.reset(options={"tilt": 45})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"yaw": 0})
    with pytest.raises(ValueError, match="'series' must be in"):
        env.reset(options={"series": 30})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be an int"):
        env.step(5)
    with pytest.raises(ValueError, match="split must be one of"):
        FrontalShotEnv(faces=billboard_faces, split="val")
    with pytest.raises(ValueError, match="backend must be one of"):
        FrontalShotEnv(faces=billboard_faces, backend="unreal")


def test_render_shows_the_view(billboard_faces):
    env = FrontalShotEnv(faces=billboard_faces, backend="lookup", render_mode="rgb_array")
    env.reset(options={"series": 2, "tilt": 30, "pan": -45})
    env.step(3)
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
    view = np.asarray(billboard_faces.view(2, 30, -60))
    assert np.abs(frame[100:].astype(int) - view[100:]).max() == 0  # below the text, the unaltered view
    assert np.abs(frame[:60].astype(int) - view[:60]).sum() > 0  # the text is written on it


def test_target_option(billboard_faces):
    env = FrontalShotEnv(faces=billboard_faces, backend="lookup", target=(30, -45))
    _, info = env.reset(options={"series": 0, "tilt": 30, "pan": -30})
    _, reward, _, _, info = env.step(3)
    assert info["error"] == 0.0 and reward == 1.0
