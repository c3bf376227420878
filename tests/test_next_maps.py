"""With frozen convolutions the fast DQN keeps each replay entry's next-observation conv maps for the double-Q
argmax: the targets are those of the full next-state evaluation, and a load or an overwritten entry forgets them."""
import numpy as np
import pytest
import torch

from mjfrontal.agents.fast_dqn import _extractor
from mjfrontal.agents.network import TableINet
from mjfrontal.agents.pose import save_pose_net
from mjfrontal.training import get_preset
from mjfrontal.training.dqn import make_env, make_model

pytestmark = pytest.mark.usefixtures("one_thread")


def _model(tmp_path, faces, freeze: str):
    torch.manual_seed(3)
    net = TableINet(n_outputs=2)
    for bn in (m for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d)):  # non-trivial statistics
        bn.running_mean.uniform_(-0.2, 0.2)
        bn.running_var.uniform_(0.5, 2.0)
    trunk = save_pose_net(net.eval(), tmp_path / "pose.safetensors")
    config = get_preset("smoke", init_from=str(trunk), freeze=freeze, augment_shift=4, total_steps=400,
                        bf16=False).resolved()
    env = make_env(config, faces)
    model = make_model(config, env)
    model.learn(total_timesteps=config.total_steps)
    env.close()
    return model


def test_the_kept_maps_give_the_full_evaluations_targets(tmp_path, billboard_faces):
    model = _model(tmp_path, billboard_faces, "convolutions")
    assert model._maps_valid.sum() > 100  # the updates used and filled the cache
    extractor = _extractor(model.q_net)
    buffer = model.replay_buffer
    for seed in range(5):
        inds = np.random.default_rng(seed).integers(0, buffer.buffer_size if buffer.full else buffer.pos, 32)
        batch = model._sample(inds)
        kept = model._td_job(inds, batch, None)
        full = model.td_target(batch.next_observations, batch.rewards, batch.dones,
                               model._cached_target_q(inds), extractor.folded_weights())
        assert torch.equal(kept, full)
        fresh = extractor.conv_maps(extractor.prepare(batch.next_observations))
        torch.testing.assert_close(model._maps[inds], fresh, rtol=0, atol=1e-6)


def test_a_load_or_an_overwritten_entry_forgets_the_maps(tmp_path, billboard_faces):
    model = _model(tmp_path, billboard_faces, "convolutions")
    pos = model.replay_buffer.pos
    model._maps_valid[pos] = True
    obs = model.replay_buffer.observations[pos]
    model._store_transition(model.replay_buffer, np.zeros(1, dtype=np.int64), obs, np.zeros(1), np.zeros(1),
                            [{}])
    assert not model._maps_valid[pos] and model._maps_valid.any()
    model.set_parameters(model.get_parameters())
    assert not model._maps_valid.any()


def test_trained_convolutions_keep_no_maps(tmp_path, billboard_faces):
    model = _model(tmp_path, billboard_faces, "none")
    assert model._maps is None and not model._maps_valid.any()


def test_the_kept_maps_are_saved_and_restored_with_a_checkpoint(tmp_path, billboard_faces):
    """Saved, not recomputed on resume: a map computed in another batch can differ in its last bit."""
    from mjfrontal.training.checkpoint import load_checkpoint, save_checkpoint

    model = _model(tmp_path, billboard_faces, "convolutions")
    assert model._maps is not None and model._maps_valid.any()
    config = get_preset("smoke", freeze="convolutions", augment_shift=4, total_steps=400, bf16=False).resolved()
    ckpt = save_checkpoint(model, tmp_path / "run", config.to_dict())
    fresh = make_model(config, env := make_env(config, billboard_faces))
    try:
        assert fresh._maps is not None and not fresh._maps_valid.any()
        load_checkpoint(fresh, ckpt)
        assert np.array_equal(fresh._maps_valid, model._maps_valid)
        assert torch.equal(fresh._maps[fresh._maps_valid], model._maps[model._maps_valid])
    finally:
        env.close()
