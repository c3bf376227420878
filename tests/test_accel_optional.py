"""The accelerators are optional: the plain Double DQN (agents/dqn.py) is torch alone and computes what the fast one
does; without a C++ compiler the training pipeline's default path trains on torch's ops, and a requested fused or
native path fails naming what to install."""
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from mjfrontal.agents.dqn import DoubleDQN
from mjfrontal.agents.extractors import table_i_policy_kwargs
from mjfrontal.training.config import get_preset
from mjfrontal.training.dqn import make_env, make_model

pytestmark = pytest.mark.usefixtures("one_thread")


def _plain(config, env) -> DoubleDQN:
    return DoubleDQN("CnnPolicy", env, learning_rate=config.learning_rate, buffer_size=config.buffer_size,
                     learning_starts=config.learning_starts, batch_size=config.batch_size, gamma=config.gamma,
                     train_freq=1, target_update_interval=config.target_update_interval,
                     policy_kwargs=table_i_policy_kwargs(),
                     seed=config.seed, device="cpu", huber_delta=config.huber_delta)


def test_plain_double_dqn_is_the_fast_one_s_function_and_learns(synthetic_faces):
    config = get_preset("smoke", bf16=False, fused=False, target_cache=False, torch_threads=1).resolved()
    env = make_env(config, synthetic_faces)
    try:
        plain, fast = _plain(config, env), make_model(config, env)
        # the same seed draws the same initial network, and both compute the same Q-values
        for (name, a), b in zip(plain.q_net.state_dict().items(), fast.q_net.state_dict().values(), strict=True):
            assert torch.equal(a, b), name
        obs = torch.randint(0, 256, (8, 3, 64, 64), dtype=torch.uint8)
        rewards, dones = torch.rand(8, 1), (torch.arange(8) % 3 == 0).float().reshape(-1, 1)
        plain.q_net.set_training_mode(True)  # the target is computed in inference mode whatever the mode
        torch.testing.assert_close(plain.td_target(obs, rewards, dones), fast.td_target(obs, rewards, dones),
                                   rtol=1e-5, atol=1e-5)
        assert plain.q_net.training, "td_target gives the network back in the mode it found it"
        before = [p.detach().clone() for p in plain.q_net.parameters()]
        plain.learn(config.learning_starts + 30)
    finally:
        env.close()
    stats = plain.pop_train_stats()
    assert stats["updates"] == plain._n_updates > 0 and np.isfinite(stats["loss"]) and np.isfinite(stats["mean_q"])
    assert any(not torch.equal(a, b) for a, b in zip(before, plain.q_net.parameters(), strict=True))


def test_the_plain_dqn_imports_no_accelerator():
    code = ("import sys, mjfrontal.agents.dqn, mjfrontal.agents.extractors\n"
            "assert not [m for m in sys.modules if m.startswith('mjfrontal.accel')]\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr[-2000:]


NO_COMPILER = """
import sys
from mjfrontal.accel import cpp_update, kernels
from mjfrontal.data import load_faces
from mjfrontal.training.config import get_preset
from mjfrontal.training.dqn import make_env, make_model

faces = load_faces(dataset="synthetic", cache_dir=sys.argv[1], progress=False)
config = get_preset("smoke", total_steps=150, torch_threads=1).resolved()  # fused: False, native: auto
assert not config.fused and not config.native, config
env = make_env(config, faces)
make_model(config, env).learn(150)
# the kernels were tried once (the extractor falls back to torch's ops), the C++ update never
assert kernels._library.outcome[1] is not None and cpp_update._ops.outcome is None
assert not get_preset("paper").resolved().fused  # auto: off where they do not build
for flags in ({"fused": True}, {"fused": True, "native": True}):
    try:
        make_model(config.replace(**flags), env)
    except kernels.KernelBuildError as e:
        print(e)
    else:
        raise AssertionError(f"{flags} built without a compiler")
"""


def test_without_a_compiler_the_plain_path_trains_and_fused_names_the_extra(synthetic_faces, cache_dir, tmp_path):
    env = {**os.environ, "CXX": str(tmp_path / "no-such-compiler")}
    result = subprocess.run([sys.executable, "-c", NO_COMPILER, str(cache_dir)], env=env, capture_output=True,
                            text=True, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    lines = result.stdout.strip().splitlines()
    assert len(lines) >= 2 and lines[0].startswith("fused=True needs the C++ kernels of mjfrontal.accel")
    for line in lines:
        assert "pip install 'mjfrontal[accel]'" in line and "no-such-compiler" in line
