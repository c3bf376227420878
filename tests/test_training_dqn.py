"""The DQN learner: the double-Q target, the target cache, the paper preset as SB3/torch receive it, and the
trained network's input convention."""
import math

import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import configure

from mjfrontal.accel.optim import FusedRMSprop
from mjfrontal.agents.fast_extractor import FastTableIExtractor
from mjfrontal.agents.network import TableINet, standalone_net
from mjfrontal.training import get_preset, rgb01_preprocess
from mjfrontal.training.config import PAPER, DQNConfig
from mjfrontal.training.dqn import make_env, make_model

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture
def model(synthetic_faces):
    config = get_preset("smoke", bf16=False, torch_threads=1).resolved()
    env = make_env(config, synthetic_faces)
    yield make_model(config, env)
    env.close()


def _disagree(model):
    """Online and target networks made to disagree: the target's Q(s, a) is the online Q(s, a + 1)."""
    torch.manual_seed(3)
    online, target = model.q_net.q_net[0], model.q_net_target.q_net[0]
    torch.nn.init.normal_(online.weight, std=1.0)
    torch.nn.init.normal_(online.bias, std=1.0)
    with torch.no_grad():
        target.weight.copy_(online.weight.roll(-1, dims=0))
        target.bias.copy_(online.bias.roll(-1, dims=0))


def test_double_q_target(model):
    _disagree(model)
    next_obs = torch.randint(0, 256, (16, 3, 64, 64), dtype=torch.uint8)
    rewards, dones = torch.rand(16, 1), (torch.arange(16) % 4 == 0).float().reshape(-1, 1)
    target = model.td_target(next_obs, rewards, dones)

    with torch.no_grad():
        model.q_net.set_training_mode(False)
        q_online, q_target = model.q_net(next_obs), model.q_net_target(next_obs)
    a_star = q_online.argmax(dim=1, keepdim=True)
    assert (a_star != q_target.argmax(dim=1, keepdim=True)).any(), "the networks must disagree for this test"
    double = rewards + (1 - dones) * 0.95 * q_target.gather(1, a_star)
    vanilla = rewards + (1 - dones) * 0.95 * q_target.max(dim=1, keepdim=True).values
    torch.testing.assert_close(target, double)
    assert not torch.allclose(target, vanilla)
    # done transitions are the reward alone; a known Q_target (the cache's path) gives the same target
    torch.testing.assert_close(target[dones.bool()], rewards[dones.bool()])
    torch.testing.assert_close(model.td_target(next_obs, rewards, dones, q_target), double)


def test_td_target_uses_inference_mode_batch_norm(model):
    _disagree(model)
    next_obs = torch.randint(0, 256, (8, 3, 64, 64), dtype=torch.uint8)
    model.q_net.set_training_mode(True)
    first = model.td_target(next_obs, torch.zeros(8, 1), torch.zeros(8, 1))
    # one sample alone gets the same target: no batch statistics are involved
    alone = model.td_target(next_obs[:1], torch.zeros(1, 1), torch.zeros(1, 1))
    torch.testing.assert_close(alone, first[:1], rtol=1e-5, atol=1e-5)


def test_target_cache_matches_target_network(model):
    model.target_cache = True
    buffer = model.replay_buffer
    rng = np.random.default_rng(0)
    for _ in range(40):
        obs = rng.integers(0, 256, (1, 3, 64, 64), dtype=np.uint8)
        model._last_obs = obs
        model._store_transition(buffer, np.array([1]), obs, np.array([0.0]), np.array([False]), [{}])
    inds = np.array([0, 5, 5, 39])
    with torch.no_grad():
        direct = model.q_net_target(torch.from_numpy(buffer.next_observations[inds, 0]))
    torch.testing.assert_close(model._cached_target_q(inds), direct)
    # a target update (a hard copy of the changed online network) invalidates the cache
    _disagree(model)
    model.set_logger(configure(None, []))
    model._n_calls = model.target_update_interval - 1
    model._on_step()
    with torch.no_grad():
        updated = model.q_net_target(torch.from_numpy(buffer.next_observations[inds, 0]))
    assert not torch.allclose(updated, direct)
    torch.testing.assert_close(model._cached_target_q(inds), updated)


def test_paper_preset_reaches_sb3_and_torch(synthetic_faces):
    config = PAPER.replace(torch_threads=1).resolved()
    env = make_env(config, synthetic_faces)
    try:
        model = make_model(config, env)
    finally:
        env.close()
    opt = model.policy.optimizer
    # torch's RMSprop, or its one-call-per-step subclass with the fused kernels (same state dict)
    assert type(opt) is (FusedRMSprop if config.fused else torch.optim.RMSprop) and len(opt.param_groups) == 1
    group = opt.param_groups[0]
    assert (group["lr"], group["alpha"], group["eps"], group["momentum"], group["centered"], group["weight_decay"]) \
        == (5e-5, 0.9, 1e-7, 0, False, 0)
    assert {id(p) for p in group["params"]} == {id(p) for p in model.q_net.parameters()}
    assert model.buffer_size == model.replay_buffer.buffer_size == 500
    assert model.batch_size == 32 and model.learning_starts == 500
    assert model.target_update_interval == 500 and model.tau == 1.0
    assert (model.train_freq.frequency, model.train_freq.unit.value, model.gradient_steps) == (1, "step", 1)
    assert model.gamma == 0.95 and model.huber_delta == 1.0 and math.isinf(model.max_grad_norm)
    assert model.replay_buffer.handle_timeout_termination is False  # keras-rl: the 50th step is terminal
    assert config.total_steps == 800_000 and config.max_episode_steps == 50
    assert env.get_attr("max_episode_steps") == [50]
    assert all(m.momentum == 0.01 for m in model.policy.modules() if isinstance(m, torch.nn.BatchNorm2d))
    # SB3's schedule is a function of progress remaining over the 800k-step run
    eps = {n: model.exploration_schedule(1 - n / 800_000) for n in (0, 400_000, 800_000)}
    assert eps == pytest.approx({0: 1.0, 400_000: 0.6, 800_000: 0.2})
    assert {n: config.epsilon(n) for n in eps} == pytest.approx(eps)
    assert config.epsilon(900_000) == pytest.approx(0.1) and config.epsilon(2_000_000) == pytest.approx(0.1)
    # the paper's buffer (500) is one target interval: the target cache is on
    assert config.target_cache and model.target_cache


def test_table_i_copy_takes_rgb01_input(model):
    _disagree(model)
    obs_hwc = np.random.default_rng(1).integers(0, 256, (4, 64, 64, 3), dtype=np.uint8)
    net = standalone_net(model.q_net.features_extractor, model.q_net.q_net)
    with torch.no_grad():
        model.q_net.set_training_mode(False)
        sb3 = model.q_net(torch.from_numpy(obs_hwc).permute(0, 3, 1, 2))  # as VecTransposeImage hands it
        ours = net(rgb01_preprocess(torch.from_numpy(obs_hwc)))
    torch.testing.assert_close(ours, sb3, rtol=1e-4, atol=1e-4)


def test_extractor_matches_table_i_order():
    """relu(pool(.)) in the extractor equals Table I's pool(relu(.)), values and gradients."""
    from gymnasium import spaces

    torch.manual_seed(0)
    ext = FastTableIExtractor(spaces.Box(0, 255, (3, 64, 64), np.uint8)).train()
    ref = TableINet().train()
    ref.features.load_state_dict(ext.features.state_dict())
    ref.head[:-1].load_state_dict(ext.hidden.state_dict())
    x = torch.rand(6, 3, 64, 64)
    a = ext(x)
    b = ref.head[:-1](ref.features(x).permute(0, 2, 3, 1).flatten(1))
    torch.testing.assert_close(a, b)
    ga = torch.autograd.grad(a.sum(), ext.features[0].weight)[0]
    gb = torch.autograd.grad(b.sum(), ref.features[0].weight)[0]
    torch.testing.assert_close(ga, gb, rtol=1e-4, atol=1e-5)


def test_config_validation_and_round_trip():
    with pytest.raises(ValueError, match="unknown preset 'nope'"):
        get_preset("nope")
    with pytest.raises(ValueError, match="buffer_size=0"):
        DQNConfig(buffer_size=0)
    with pytest.raises(ValueError, match="backend='gl'"):
        DQNConfig(backend="gl")
    config = PAPER.resolved()
    assert DQNConfig.from_dict(config.to_dict()) == config
    assert PAPER.exploration_fraction == pytest.approx(900_000 / 800_000)


def test_a_non_frontal_shot_trains_and_scores_against_its_target(synthetic_faces, tmp_path):
    import json

    from mjfrontal.training import train_dqn
    from mjfrontal.training.dqn import make_env

    config = get_preset("smoke", target=(15, -30), total_steps=200, eval_every=200, eval_episodes=4)
    assert config.target == (15.0, -30.0)
    assert DQNConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config  # a JSON list reads back
    assert make_env(config, synthetic_faces).venv.envs[0].unwrapped.target == (15.0, -30.0)
    with pytest.raises(ValueError, match=r"target must be \(tilt, pan\) in degrees, got \(1,\)"):
        DQNConfig(target=(1,))
    frontal = train_dqn(get_preset("smoke", total_steps=200, eval_every=200, eval_episodes=4), synthetic_faces,
                        tmp_path / "frontal", progress=False)
    aimed = train_dqn(config, synthetic_faces, tmp_path / "aimed", progress=False)
    # the untrained network at step 0 is the same; only the scoring target differs
    assert frontal["table3"][0]["train_pan"] != aimed["table3"][0]["train_pan"]
