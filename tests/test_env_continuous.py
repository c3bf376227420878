"""The continuous-control env: rates on the sphere, continuous poses (on the procedural heads' crops)."""
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from mjfrontal.envs import FrontalShotContinuousEnv
from mjfrontal.envs.reward import raw_reward

BACKENDS = ["lookup", "mujoco"]


@pytest.fixture(params=BACKENDS)
def env(request, billboard_faces):
    env = FrontalShotContinuousEnv(faces=billboard_faces, backend=request.param, render_mode="rgb_array")
    yield env
    env.close()


def test_checkers(env):
    check_env(env)
    sb3_check_env(env, warn=True)


def test_rates_move_the_pose_and_clip(env):
    full = env.rate_max * env.decision_period  # degrees per decision at full rate, once up to speed
    _, info = env.reset(seed=0, options={"series": 1, "tilt": 0.0, "pan": 0.0})
    tilts = [env.step(np.array([1.0, 0.0], np.float32))[4]["tilt"] for _ in range(3)]
    assert 0 < tilts[0] and tilts[2] - tilts[1] == pytest.approx(full, abs=0.5)  # the flown drone ramps up first
    _, _, _, _, info = env.step(np.array([0.0, 0.0], np.float32))
    pans = [env.step(np.array([0.0, -7.0], np.float32))[4]["pan"] for _ in range(3)]  # clipped to -1
    assert pans[2] - pans[1] == pytest.approx(-full, abs=0.5) and abs(pans[0] - info["pan"]) <= full + 0.5
    for _ in range(12):
        _, _, _, _, info = env.step(np.array([0.0, -1.0], np.float32))
    assert info["pan"] == pytest.approx(-90.0, abs=0.5)  # stops at the bound


def test_reward_on_continuous_error(env):
    _, info = env.reset(options={"series": 0, "tilt": 2.0, "pan": -3.0})
    _, reward, _, _, info = env.step(np.zeros(2, np.float32))
    assert reward == pytest.approx(raw_reward(info["error"]), abs=1e-6)  # hovering: no bonus
    _, reward, _, _, info2 = env.step(np.array([-0.1, 0.1], np.float32))
    assert info2["error"] < info["error"] and reward == pytest.approx(raw_reward(info2["error"]) + 0.1, abs=1e-6)


def test_bad_actions_and_options(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="'pan' must be in"):
        env.reset(options={"pan": 120.0})


def test_same_seed_same_episode(billboard_faces):
    def run(seed):
        env = FrontalShotContinuousEnv(faces=billboard_faces, backend="lookup")
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        out = [obs.tobytes()]
        for _ in range(30):
            obs, r, *_ = env.step(env.action_space.sample())
            out.append((obs.tobytes(), r))
        return out
    assert run(3) == run(3)
