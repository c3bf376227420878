"""The C++ update (mjfrontal.accel.cpp_update) against the Python fused path it stands in for: the same
training to the bit, the same greedy actions, and clear refusals where it does not apply."""
import dataclasses
import os

import numpy as np
import pytest
import torch

from mjfrontal.accel import cpp_update
from mjfrontal.agents.fast_dqn import FastDoubleDQN
from mjfrontal.training.config import get_preset, torch_threads
from mjfrontal.training.dqn import make_env, make_model

# a user without a compiler (or ninja) skips these; CI has both, so there a failed build fails them
NO_NATIVE = not cpp_update.available() and os.environ.get("CI") != "true"
pytestmark = [pytest.mark.skipif(NO_NATIVE, reason="the C++ update (a torch extension) did not build here"),
              pytest.mark.usefixtures("one_thread")]


def _trained(faces, steps: int, **overrides):
    config = get_preset("smoke", fused=True, torch_threads=1, **overrides).resolved()
    env = make_env(config, faces)
    try:
        model = make_model(config, env)
        model.learn(steps)
    finally:
        env.close()
    return model


@pytest.mark.parametrize("td_thread", [False, True], ids=["sequential", "worker-thread"])
def test_native_update_is_the_python_fused_update_bit_for_bit(synthetic_faces, td_thread):
    # The worker thread outlives a run: one trained with two torch threads first must not leave it at two
    # (a second thread changes oneDNN's sums), as the Python path's per-model thread pool never is.
    with torch_threads(2):
        _trained(synthetic_faces, 120, td_thread=True, native=True)
    # 300 smoke steps: 200 updates, two target updates (the cache refilled), greedy actions from the C++ side
    python, cpp = (_trained(synthetic_faces, 300, td_thread=td_thread, native=flag) for flag in (False, True))
    assert not python.native and cpp.native
    for (name, a), b in zip(python.policy.state_dict().items(), cpp.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b), name
    for p, q in zip(python.policy.optimizer.param_groups[0]["params"], cpp.policy.optimizer.param_groups[0]["params"],
                    strict=True):
        a, b = python.policy.optimizer.state[p], cpp.policy.optimizer.state[q]
        assert torch.equal(a["square_avg"], b["square_avg"]) and torch.equal(a["step"], b["step"])
        assert torch.equal(p.grad, q.grad)
    assert np.array_equal(python.replay_buffer.actions, cpp.replay_buffer.actions)
    assert np.array_equal(python._tq_valid, cpp._tq_valid)
    assert torch.equal(python._tq[python._tq_valid], cpp._tq[cpp._tq_valid])
    assert python.pop_train_stats() == cpp.pop_train_stats()


def test_greedy_actions_are_the_python_path_s(synthetic_faces):
    model = _trained(synthetic_faces, 150, native=True)
    obs = model.replay_buffer.observations[:9, 0]
    q_python = model._q_eval(model.q_net, torch.from_numpy(obs))
    assert torch.equal(cpp_update.q_values(torch.from_numpy(obs), model.q_net), q_python)
    actions, _ = model.policy.predict(obs, deterministic=True)  # the lean path
    assert np.array_equal(actions, q_python.argmax(dim=1).numpy())
    one, _ = model.policy.predict(obs[0], deterministic=True)  # unbatched: SB3's own path
    assert one.shape == () and one == actions[0]


def test_native_refuses_what_it_does_not_run(synthetic_faces):
    config = get_preset("smoke", fused=False, native=True, torch_threads=1).resolved()
    env = make_env(config, synthetic_faces)
    try:
        with pytest.raises(ValueError, match="native needs fused and target_cache"):
            make_model(config, env)
        with pytest.raises(ValueError, match=r"native not decided: pass config.resolved\(\), not the config"):
            make_model(config.replace(native=None), env)  # the auto setting is resolved()'s to decide
        with pytest.raises(ValueError, match=r"native must be True or False, got None \(DQNConfig.resolved\(\)"):
            FastDoubleDQN("CnnPolicy", env, native=None)  # nor does the agent decide it
        model = make_model(config.replace(fused=True), env)
        model.q_net.features_extractor.blocks[1][0].stride = (2, 2)
        with pytest.raises(ValueError, match="Table I's network"):
            cpp_update.check_network(model.q_net)
    finally:
        env.close()


def test_update_args_are_the_op_s_arguments():
    """The Python UpdateArgs passes its fields by name to the op, whose schema lists update.cpp's UpdateArgs
    fields in the struct's order: the three name the same fields, in the same order."""
    names = [f.name for f in dataclasses.fields(cpp_update.UpdateArgs)]
    assert cpp_update.op_argument_names() == names and len(names) == 22
