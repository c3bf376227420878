"""The fused CPU kernels (mjfrontal.accel.kernels) against torch's own modules, and the fused DQN update."""
import copy
import os

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from gymnasium import spaces
from torch import nn

from mjfrontal.accel import kernels
from mjfrontal.accel.backward import DenseTraining
from mjfrontal.accel.optim import FusedRMSprop
from mjfrontal.agents.fast_extractor import FastTableIExtractor, _fold_bn
from mjfrontal.training.config import get_preset
from mjfrontal.training.dqn import make_env, make_model

# a user without a C++ compiler skips these; CI has one, so there a failed build fails them
NO_KERNELS = not kernels.available() and os.environ.get("CI") != "true"
pytestmark = pytest.mark.skipif(NO_KERNELS, reason="no C++ compiler built the fused kernels")

SHAPES = [(16, 30), (32, 13), (64, 4), (32, 15)]  # Table I's conv outputs, and an odd size


def _bn(c: int, seed: int) -> nn.BatchNorm2d:
    torch.manual_seed(seed)
    bn = nn.BatchNorm2d(c, eps=1e-3, momentum=0.01)
    with torch.no_grad():
        bn.weight.uniform_(-1, 2)  # negative scales too: the pooled maximum is taken after normalising
        bn.bias.uniform_(-1, 1)
        bn.running_mean.uniform_(-1, 1)
        bn.running_var.uniform_(0.5, 2)
    return bn


def _fold_bn_correctly_rounded(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> tuple[torch.Tensor, torch.Tensor]:
    """``_fold_bn`` with the sqrt taken in float64 and rounded once to float32 (correctly rounded)."""
    scale = bn.weight / (bn.running_var + bn.eps).double().sqrt().float()
    return conv.weight * scale.reshape(-1, 1, 1, 1), (conv.bias - bn.running_mean) * scale + bn.bias


@pytest.mark.parametrize("c, h", SHAPES)
def test_bn_relu_pool_matches_torch_float32(c, h):
    ref_bn, bn = _bn(c, 0), _bn(c, 0)
    y = (torch.randn(8, c, h, h) * 3 + 1).contiguous(memory_format=torch.channels_last)
    y_ref, y_fused = y.clone().requires_grad_(), y.clone().requires_grad_()
    ref = torch.relu(F.max_pool2d(ref_bn(y_ref), 2))
    out = kernels.bn_relu_pool(y_fused, bn)
    assert out.shape == ref.shape and out.is_contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-5)
    g = torch.randn_like(ref)
    ref.backward(g)
    out.backward(g)
    torch.testing.assert_close(y_fused.grad, y_ref.grad, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(bn.weight.grad, ref_bn.weight.grad, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(bn.bias.grad, ref_bn.bias.grad, rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(bn.running_mean, ref_bn.running_mean)
    torch.testing.assert_close(bn.running_var, ref_bn.running_var)
    assert int(bn.num_batches_tracked) == 1


def test_unsupported_maps_are_refused():
    with pytest.raises(ValueError, match="16, 32 and 64 channels, not 8"):
        kernels.pool_relu(torch.zeros(1, 8, 4, 4))
    with pytest.raises(TypeError, match="float32 or bfloat16"):
        kernels.pool_relu(torch.zeros(1, 16, 4, 4, dtype=torch.float64))
    with pytest.raises(ValueError, match="momentum"):
        kernels.bn_relu_pool(torch.zeros(2, 16, 4, 4), nn.BatchNorm2d(16, momentum=None))


def test_bn_relu_pool_bfloat16_is_as_close_as_torch_autocast():
    ref_bn, bn = _bn(16, 1), _bn(16, 1)
    y = torch.randn(32, 16, 30, 30).contiguous(memory_format=torch.channels_last)
    exact = torch.relu(F.max_pool2d(copy.deepcopy(ref_bn).double()(y.double()), 2)).float()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        torch_bf16 = torch.relu(F.max_pool2d(ref_bn(y.bfloat16()), 2)).float()
    ours = kernels.bn_relu_pool(y.bfloat16(), bn).float()
    assert ours.dtype == torch.float32
    assert (ours - exact).abs().max() <= (torch_bf16 - exact).abs().max()


def test_pool_relu_and_image_conversion_are_exact():
    y = torch.randn(4, 32, 13, 13).contiguous(memory_format=torch.channels_last)
    for dtype in (torch.float32, torch.bfloat16):
        assert torch.equal(kernels.pool_relu(y.to(dtype)), torch.relu(F.max_pool2d(y.to(dtype), 2)))
        obs = torch.randint(0, 256, (5, 3, 64, 64), dtype=torch.uint8)
        ref = obs.contiguous(memory_format=torch.channels_last).to(dtype).mul_(1 / 255)
        ours = kernels.images_to_nhwc(obs, dtype, 1 / 255)
        assert torch.equal(ours, ref) and ours.stride() == ref.stride()


@pytest.mark.parametrize("w", [64, 10])  # 64: the observations' width (AVX-512 path where the CPU has it)
@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_space_to_depth_conversion_is_exact(dtype, w):
    obs = torch.randint(0, 256, (3, 3, 8, w), dtype=torch.uint8)
    obs[0, :, 0, :3] = torch.tensor([0, 255, 128], dtype=torch.uint8)
    scaled = obs.to(torch.float32).mul(1 / 255).to(dtype)  # float(u8) * scale, then one rounding
    n = obs.shape[0]
    ref = F.pixel_unshuffle(scaled, 2).reshape(n, 3, 2, 2, 4, w // 2).permute(0, 2, 3, 1, 4, 5)
    ref = ref.reshape(n, 12, 4, w // 2)  # channel (2a + b) 3 + c holds pixel (2i + a, 2j + b) of colour c
    ours = kernels.images_to_nhwc(obs, dtype, 1 / 255, s2d=True)
    assert torch.equal(ours, ref) and ours.is_contiguous(memory_format=torch.channels_last)


def test_space_to_depth_conv_is_the_stride_2_conv():
    obs = torch.randint(0, 256, (4, 3, 64, 64), dtype=torch.uint8)
    weight = torch.randn(16, 3, 5, 5, dtype=torch.float64, requires_grad=True)
    ref = F.conv2d(obs.float().mul(1 / 255).double(), weight, stride=2)
    x = kernels.images_to_nhwc(obs, torch.float32, 1 / 255, s2d=True)
    assert x.shape == (4, 12, 32, 32)
    out = F.conv2d(x.double(), kernels.s2d_weight(weight))
    torch.testing.assert_close(out, ref, rtol=1e-12, atol=1e-12)
    g = torch.randn_like(ref)
    torch.testing.assert_close(torch.autograd.grad(out, weight, g)[0], torch.autograd.grad(ref, weight, g)[0])
    with pytest.raises(TypeError, match="even H and W"):
        kernels.images_to_nhwc(torch.zeros(1, 3, 63, 64, dtype=torch.uint8), torch.float32, 1.0, s2d=True)
    with pytest.raises(TypeError, match=r"uint8 \(N, 3, H, W\)"):
        kernels.images_to_nhwc(torch.zeros(1, 3, 8, 8), torch.float32, 1.0)


def test_fused_rmsprop_follows_torch_and_shares_its_state_dict():
    shapes = [(16, 3, 5, 5), (16,), (256, 128), (5,)]
    torch.manual_seed(0)
    start = [torch.randn(s) for s in shapes]
    ours = [p.clone().requires_grad_() for p in start]
    theirs = [p.clone().requires_grad_() for p in start]
    kwargs = dict(lr=5e-5, alpha=0.9, eps=1e-7)
    opt, ref = FusedRMSprop(ours, **kwargs), torch.optim.RMSprop(theirs, foreach=True, **kwargs)
    for _ in range(30):
        for p, q in zip(ours, theirs, strict=True):
            p.grad = torch.randn(p.shape)
            q.grad = p.grad.clone()
        versions = [p._version for p in ours]
        opt.step()
        ref.step()
        assert all(p._version > v for p, v in zip(ours, versions, strict=True)), "autograd must see the in-place update"
    for p, q in zip(ours, theirs, strict=True):  # torch's sqrt is 0.5001 ulp: an odd last bit, nothing more
        torch.testing.assert_close(p, q, rtol=1e-6, atol=1e-9)
    state = opt.state_dict()
    assert set(state["state"][0]) == {"step", "square_avg"} and float(state["state"][0]["step"]) == 30
    restored = torch.optim.RMSprop(theirs, **kwargs)
    restored.load_state_dict(state)
    torch.testing.assert_close(restored.state[theirs[2]]["square_avg"], opt.state[ours[2]]["square_avg"])
    # settings the kernel does not implement run torch's own step
    p = torch.zeros(3, requires_grad=True)
    p.grad = torch.ones(3)
    FusedRMSprop([p], lr=0.1, momentum=0.5).step()
    q = torch.zeros(3, requires_grad=True)
    q.grad = torch.ones(3)
    torch.optim.RMSprop([q], lr=0.1, momentum=0.5).step()
    assert torch.equal(p, q)


def test_fused_extractor_is_the_same_network():
    """Training forward/backward and inference of the fused extractor against torch's modules (float32)."""
    space = spaces.Box(0, 255, (3, 64, 64), np.uint8)
    torch.manual_seed(0)
    plain, fast = FastTableIExtractor(space), FastTableIExtractor(space)
    fast.load_state_dict(plain.state_dict())
    fast.fused = True
    obs = torch.randint(0, 256, (16, 3, 64, 64), dtype=torch.uint8)
    out_plain = plain.train_features(plain.prepare(obs))
    out_fast = fast.train_features(fast.prepare(obs))
    torch.testing.assert_close(out_fast, out_plain, rtol=1e-4, atol=1e-4)
    out_plain.square().sum().backward()
    out_fast.square().sum().backward()
    for (name, p), q in zip(plain.named_parameters(), fast.parameters(), strict=True):
        if name.endswith("bias") and name.startswith("features.") and int(name.split(".")[1]) % 4 == 0:
            continue  # a conv bias before batch norm: its gradient is zero up to rounding
        torch.testing.assert_close(q.grad, p.grad, rtol=1e-3, atol=1e-4, msg=name)
    for a, b in zip(plain.buffers(), fast.buffers(), strict=True):
        torch.testing.assert_close(b, a)
    torch.testing.assert_close(fast.inference(fast.prepare(obs)), plain.inference(plain.prepare(obs)),
                               rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_conv_weights_fold_batch_norm_as_torch_does(dtype):
    space = spaces.Box(0, 255, (3, 64, 64), np.uint8)
    torch.manual_seed(0)
    extractor = FastTableIExtractor(space).to(memory_format=torch.channels_last)
    for i, (conv, bn, _, _) in enumerate(extractor.blocks):
        bn.load_state_dict(_bn(bn.num_features, i).state_dict())
        s2d = i == 0
        w, b = kernels.conv_weights(conv, dtype, s2d=s2d, bn=bn)
        with torch.no_grad():
            w_ref, b_ref = _fold_bn(conv, bn)
            w_ref = kernels.s2d_weight(w_ref) if s2d else w_ref
            w_exact, b_exact = _fold_bn_correctly_rounded(conv, bn)
            w_exact = kernels.s2d_weight(w_exact) if s2d else w_exact
        # torch's expression, in the same order, with a correctly rounded sqrt: bit for bit on every CPU
        assert torch.equal(w, w_exact.to(dtype)) and torch.equal(b, b_exact.to(dtype))
        # torch's vectorised sqrt (SLEEF, 0.5001 ulp) may round a scale differently, in a few channels on one CPU
        # and a sixth of them on another (AVX-512): a last bit of the scale, then the product's rounding
        for ours, theirs in ((w, w_ref.to(dtype)), (b, b_ref.to(dtype))):
            torch.testing.assert_close(ours, theirs, rtol=4 * torch.finfo(dtype).eps, atol=0)
        assert w.is_contiguous(memory_format=torch.channels_last)
        w, b = kernels.conv_weights(conv, dtype, s2d=s2d)  # no batch norm: the conv's own weights
        with torch.no_grad():
            assert torch.equal(w, (kernels.s2d_weight(conv.weight) if s2d else conv.weight).to(dtype))
            assert torch.equal(b, conv.bias.to(dtype))
    with pytest.raises(ValueError, match=r"\(O, 3, 5, 5\).*\(32, 16, 3, 3\)"):
        kernels.conv_weights(extractor.blocks[1][0], dtype, s2d=True)


def test_training_without_autograd_is_autograd_bit_for_bit(synthetic_faces):
    """DoubleDQN's fused update (conv and dense stacks outside autograd, weight gradients on the td
    thread) against autograd through the fused extractor: the same loss, gradients and running statistics."""
    model, env = _smoke_model(synthetic_faces, td_thread=True)
    try:
        model.learn(model.learning_starts + 5)
    finally:
        env.close()
    reference = copy.deepcopy(model.policy)
    inds = np.arange(32)
    batch = model._sample(inds)
    actions, target = batch.actions.long(), batch.rewards + 0.5  # any target will do
    model.policy.optimizer.zero_grad(set_to_none=True)
    q_all = model._q_train(batch.observations)
    model._conv_training.commit_running_stats()
    loss = model._fused_backward(q_all, actions, target)

    extractor = reference.q_net.features_extractor
    reference.set_training_mode(True)
    q_ref = reference.q_net.q_net(extractor.train_features(extractor.prepare(batch.observations)))
    loss_ref = F.huber_loss(q_ref.gather(1, actions), target, delta=model.huber_delta)
    loss_ref.backward()
    assert torch.equal(q_all, q_ref.detach()) and torch.equal(loss, loss_ref.detach())
    for (name, p), q in zip(reference.q_net.named_parameters(), model.q_net.parameters(), strict=True):
        assert torch.equal(q.grad, p.grad), name
    for (name, a), b in zip(reference.q_net.named_buffers(), model.q_net.buffers(), strict=True):
        assert torch.equal(a, b), name
    with pytest.raises(RuntimeError, match="backward needs a forward"):
        model._conv_training.backward(torch.zeros(model._conv_training.saved_shape))
    with pytest.raises(ValueError, match="Linear, ReLU"):
        DenseTraining([nn.Linear(4, 4), nn.Linear(4, 2)])


def _smoke_model(faces, **overrides):
    config = get_preset("smoke", torch_threads=1, fused=True, **overrides).resolved()
    env = make_env(config, faces)
    return make_model(config, env), env


def test_td_thread_gives_the_sequential_update_bit_for_bit(synthetic_faces):
    runs = []
    for td_thread in (False, True):
        model, env = _smoke_model(synthetic_faces, td_thread=td_thread)
        try:
            model.learn(250)
        finally:
            env.close()
        runs.append(model)
    sequential, threaded = runs
    assert isinstance(sequential.policy.optimizer, FusedRMSprop)
    assert sequential._td_pool is None and threaded._td_pool is not None
    for (name, a), b in zip(sequential.policy.state_dict().items(), threaded.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b), name
    assert np.array_equal(sequential.replay_buffer.actions, threaded.replay_buffer.actions)


def test_fused_training_learns_and_keeps_the_target_consistent(synthetic_faces):
    model, env = _smoke_model(synthetic_faces)
    try:
        model.learn(400)
    finally:
        env.close()
    stats = model.pop_train_stats()
    assert stats["updates"] > 0 and np.isfinite(stats["loss"])
    # the target's cached folded weights equal a fresh fold of the target network
    buffer = model.replay_buffer
    inds = np.arange(8)
    model.invalidate_caches()
    cached = model._cached_target_q(inds)
    extractor = model.q_net_target.features_extractor
    extractor.cache_folded = False
    torch.testing.assert_close(model._q_eval(model.q_net_target, torch.from_numpy(buffer.next_observations[inds, 0])),
                               cached)


def test_build_error_names_the_compiler(tmp_path, monkeypatch):
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    with pytest.raises(kernels.KernelBuildError, match="no-such-compiler"):
        kernels.build(cache_dir=tmp_path)
    assert not list((tmp_path / "kernels").glob("*.so")), "nothing half-written"


def test_sb3_save_and_load_with_the_td_thread(synthetic_faces, tmp_path):
    """SB3's own zip format (not ours: runs use safetensors checkpoints) still works with the thread pool."""
    model, env = _smoke_model(synthetic_faces, td_thread=True)
    try:
        model.learn(150)
        model.save(tmp_path / "sb3.zip")
        loaded = type(model).load(tmp_path / "sb3.zip", env=env, fused=True, td_thread=True)
    finally:
        env.close()
    for (name, a), b in zip(model.policy.state_dict().items(), loaded.policy.state_dict().values(), strict=True):
        assert torch.equal(a, b), name
