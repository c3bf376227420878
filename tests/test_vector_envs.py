"""Gymnasium's async vector env of the flown envs: forked workers (the default context on Linux), each making its
own GL contexts, give every sub-env exactly the episode a single env with its seed gives, bit for bit, with
Gymnasium's worker and with mjfrontal's polling one."""
import gymnasium as gym
import numpy as np
import pytest

import mjfrontal  # noqa: F401  (registers the ids)
from mjfrontal.envs.vector import polling_worker

STEPS = 6


def _episodes(env, seeds, actions):
    """Observations, rewards and poses of each step, starting at reset(seed=...)."""
    obs, info = env.reset(seed=seeds)
    out = [(obs, None, (info["tilt"], info["pan"]))]
    for a in actions:
        obs, reward, _, _, info = env.step(a)
        out.append((obs, reward, (info["tilt"], info["pan"])))
    return out


@pytest.mark.parametrize("env_id, live, worker", [("mjfrontal/FrontalShotContinuous-v1", True, None),
                                                  ("mjfrontal/FrontalShot-v1", False, None),
                                                  ("mjfrontal/FrontalShot-v1", False, polling_worker)])
def test_async_vector_env_gives_the_single_envs_episodes(env_id, live, worker, synthetic_faces, synthetic_hpid,
                                                         cache_dir):
    kwargs = {"cache_dir": str(cache_dir), "backend": "mujoco",
              **({"dataset": "synthetic"} if live else {"hpid": str(synthetic_hpid)})}
    rng = np.random.default_rng(0)
    if live:
        actions = rng.uniform(-1, 1, (STEPS, 2, 2)).astype(np.float32)
    else:
        actions = rng.integers(0, 5, (STEPS, 2))
    alone = []
    for i, seed in enumerate((3, 4)):  # first: the parent has made GL contexts of its own when it forks
        env = gym.make(env_id, **kwargs)
        try:
            alone.append(_episodes(env, seed, actions[:, i]))
        finally:
            env.close()
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="async",
                       vector_kwargs={"worker": worker} if worker else None, **kwargs)
    try:
        together = _episodes(vec, 3, actions)  # the workers are seeded 3 and 4
    finally:
        vec.close()
    for i, seed in enumerate((3, 4)):
        for step, ((obs, reward, pose), (vobs, vreward, vpose)) in enumerate(zip(alone[i], together, strict=True)):
            assert np.array_equal(obs, vobs[i]), (seed, step)
            assert reward is None or reward == vreward[i], (seed, step)
            assert pose == (vpose[0][i], vpose[1][i]), (seed, step)
    assert not np.array_equal(together[-1][0][0], together[-1][0][1])  # two episodes, not one twice
