"""The moving subject: head motion models, the relative pose, and both backends showing the turned head."""
import math

import numpy as np
import pytest

from mjfrontal.agents.policies import OracleAgent, StayAgent
from mjfrontal.data import PANS, TILTS
from mjfrontal.envs import FrontalShotContinuousEnv, FrontalShotEnv
from mjfrontal.envs.motion import HeadMotion, relative_pose
from mjfrontal.evaluation.protocol import evaluate
from mjfrontal.sim.orbit import direction, nearest_grid_index


def test_relative_pose_special_cases():
    assert relative_pose(15.0, 30.0, 0.0, 0.0) == (15.0, 30.0)
    assert relative_pose(15.0, 30.0, 0.0, 20.0) == pytest.approx((15.0, 10.0))
    assert relative_pose(25.0, 0.0, 10.0, 0.0) == pytest.approx((15.0, 0.0), abs=1e-12)
    for head in [(10.0, -35.0), (-20.0, 40.0)]:
        assert relative_pose(*head, *head) == pytest.approx((0.0, 0.0), abs=1e-9)


def test_relative_pose_is_a_rotation():
    """Angles between two orbit directions are kept in the head frame (a rigid turn of the head)."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        a, b, head = rng.uniform(-50, 50, 2), rng.uniform(-50, 50, 2), rng.uniform(-30, 30, 2)
        before = np.dot(direction(*a), direction(*b))
        after = np.dot(direction(*relative_pose(*a, *head)), direction(*relative_pose(*b, *head)))
        assert after == pytest.approx(before, abs=1e-12)


def test_turn_bounces_at_constant_speed():
    motion = HeadMotion("turn", speed=10.0, pan_limit=25.0)
    rng = np.random.default_rng(3)
    motion.reset(rng)
    pans = np.array([0.0] + [motion.step(rng)[1] for _ in range(12)])
    steps = np.diff(pans)
    assert np.abs(pans).max() <= 25.0 and np.abs(pans).max() == 20.0  # 30 reflects to 20
    assert set(np.abs(steps).round(9)) == {0.0, 10.0}  # 10 degrees a step; 5 out and 5 back at a bounce
    assert (steps > 0).any() and (steps < 0).any()
    assert motion.tilt == 0.0


def test_random_walk_keeps_speed_and_limits():
    motion = HeadMotion("random_walk", speed=4.0, tilt_limit=10.0, pan_limit=30.0)
    rng = np.random.default_rng(1)
    motion.reset(rng)
    poses = np.array([motion.step(rng) for _ in range(400)])
    assert np.abs(poses[:, 0]).max() <= 10.0 and np.abs(poses[:, 1]).max() <= 30.0
    step = np.linalg.norm(np.diff(poses, axis=0), axis=1)
    inside = (np.abs(poses[1:, 0]) < 10.0 - 4) & (np.abs(poses[1:, 1]) < 30.0 - 4) & \
             (np.abs(poses[:-1, 0]) < 10.0 - 4) & (np.abs(poses[:-1, 1]) < 30.0 - 4)
    assert inside.sum() > 50 and np.allclose(step[inside], 4.0)
    assert np.ptp(poses[:, 0]) > 10 and np.ptp(poses[:, 1]) > 30  # it goes around, not just along pan


@pytest.mark.parametrize("bad", [dict(kind="spin", speed=1.0), dict(kind="turn", speed=-1.0),
                                 dict(kind="turn", speed=math.nan), dict(kind="turn", speed=1.0, pan_limit=120.0)])
def test_bad_motion_is_rejected(bad):
    with pytest.raises(ValueError, match="head"):
        HeadMotion(**bad)


def test_lookup_shows_the_pose_relative_to_the_head(synthetic_faces):
    env = FrontalShotEnv(faces=synthetic_faces, backend="lookup", head_motion="random_walk", head_speed=6.0)
    obs, info = env.reset(seed=5, options={"series": 3, "tilt": 0, "pan": 0})
    assert (info["head_tilt"], info["head_pan"], info["tilt"], info["pan"]) == (0.0, 0.0, 0.0, 0.0)
    off_grid = 0
    for action in [0, 3, 3, 1, 4, 0, 2, 2, 0, 4]:
        obs, reward, _, _, info = env.step(action)
        assert (info["tilt"], info["pan"]) == pytest.approx(
            relative_pose(info["drone_tilt"], info["drone_pan"], info["head_tilt"], info["head_pan"]))
        assert info["drone_tilt"] in TILTS and info["drone_pan"] in PANS
        ti, pi = nearest_grid_index(info["tilt"], info["pan"])
        assert np.array_equal(obs, synthetic_faces.grid[3, ti, pi])
        off_grid += info["pan"] not in PANS
    assert off_grid > 0


def test_moving_episodes_are_deterministic(synthetic_faces):
    def episode():
        env = FrontalShotContinuousEnv(faces=synthetic_faces, backend="lookup", head_motion="random_walk",
                                       head_speed=3.0)
        obs, info = env.reset(seed=11)
        out = [(obs.tobytes(), info["head_pan"])]
        for k in range(15):
            obs, r, _, _, info = env.step(np.array([0.3, -0.5 + 0.1 * k], np.float32))
            out.append((obs.tobytes(), r, info["head_tilt"], info["head_pan"], info["tilt"]))
        return out

    assert episode() == episode()


@pytest.mark.parametrize("env_class", [FrontalShotEnv, FrontalShotContinuousEnv])
def test_mujoco_billboard_follows_the_turned_head(billboard_faces, env_class):
    env = env_class(faces=billboard_faces, backend="mujoco", head_motion="turn", head_speed=7.0)
    try:
        obs, info = env.reset(seed=2, options={"series": 1, "tilt": 15, "pan": -30})
        renderer = env.backend.renderer
        for k in range(8):
            action = [1, 4, 4, 2, 3, 0, 4, 1][k] if env_class is FrontalShotEnv else np.array([0.4, 0.8])
            obs, _, _, _, info = env.step(action)
            assert info["head_pan"] != 0.0
            assert renderer.cell == nearest_grid_index(info["tilt"], info["pan"])
            ti, pi = renderer.cell
            assert np.abs(obs.astype(int) - billboard_faces.grid[1, ti, pi]).mean() < 1.0
    finally:
        env.close()


def test_live_head_turned_looks_like_the_drone_moved(synthetic_faces):
    """Turning a live 3D head by 20 degrees of pan shows what a still head shows from 20 degrees the other way."""
    env = FrontalShotContinuousEnv(faces=synthetic_faces, backend="mujoco", split="all")
    try:
        seen, _ = env.reset(options={"series": 4, "tilt": 0.0, "pan": -20.0})
        env.reset(options={"series": 4, "tilt": 0.0, "pan": 0.0})
        env.backend.set_head(0.0, 20.0)
        turned = env.backend.observation()
        env.backend.set_head(0.0, 0.0)
        still = env.backend.observation()
        near = np.abs(turned.astype(int) - seen).mean()
        assert near < 3.0 and near < 0.3 * np.abs(still.astype(int) - seen).mean()
    finally:
        env.close()


def test_oracle_tracks_a_turning_head_better_than_stay(synthetic_faces):
    kwargs = dict(faces=synthetic_faces, backend="lookup", episodes=40, progress=False, head_motion="turn",
                  head_speed=5.0)
    oracle, = evaluate(OracleAgent(), splits=("train",), **kwargs)
    stay, = evaluate(StayAgent(), splits=("train",), **kwargs)
    # the grid leaves up to 7.5 degrees, and the head turns 5 more after the oracle's choice
    assert oracle.mean_abs_pan <= 12.5 and stay.mean_abs_pan > 2 * oracle.mean_abs_pan
