"""DrQ's random shift in the DQN update, applied as SVEA does: the online estimate's observations shifted,
the double-Q targets from the clean next observations; deterministic per seed."""
import pytest
import torch

from mjfrontal.agents.augment import RandomShift
from mjfrontal.training import get_preset
from mjfrontal.training.dqn import make_env, make_model

pytestmark = pytest.mark.usefixtures("one_thread")


def test_random_shift_moves_whole_pixels_and_repeats_per_seed():
    obs = torch.randint(0, 256, (8, 3, 64, 64), dtype=torch.uint8)
    torch.manual_seed(0)
    a = RandomShift(4)(obs)
    torch.manual_seed(0)
    b = RandomShift(4)(obs)
    assert a.dtype == torch.uint8 and a.shape == obs.shape and torch.equal(a, b)
    assert not torch.equal(a, obs)
    # each image is its own padded copy cropped at an offset within 4 pixels
    padded = torch.nn.functional.pad(obs.float(), (4, 4, 4, 4), mode="replicate").to(torch.uint8)
    for i in range(len(obs)):
        assert any(torch.equal(a[i], padded[i, :, dy:dy + 64, dx:dx + 64]) for dy in range(9) for dx in range(9))
    with pytest.raises(ValueError, match="pad"):
        RandomShift(0)


@pytest.mark.parametrize("pad", [1, 4, 16])
def test_random_shift_is_kornias_random_crop_to_the_pixel_and_draw(pad):
    import kornia.augmentation as K

    crop, shift = K.RandomCrop((64, 64), padding=pad, padding_mode="replicate"), RandomShift(pad)
    for seed, n in enumerate([32, 1, 7]):
        obs = torch.randint(0, 256, (n, 3, 64, 64), dtype=torch.uint8)
        torch.manual_seed(seed)
        theirs, after_theirs = crop(obs.float()).round().to(torch.uint8), torch.rand(4)
        torch.manual_seed(seed)
        ours, after_ours = shift(obs), torch.rand(4)
        assert torch.equal(ours, theirs) and torch.equal(after_ours, after_theirs)


def _train(faces, shift: int):
    config = get_preset("smoke", bf16=False, augment_shift=shift, total_steps=300).resolved()
    env = make_env(config, faces)
    model = make_model(config, env)
    model.learn(total_timesteps=config.total_steps)
    env.close()
    return model


def test_the_shift_changes_the_update_deterministically(synthetic_faces):
    plain, shifted, again = _train(synthetic_faces, 0), _train(synthetic_faces, 3), _train(synthetic_faces, 3)
    p, s, g = (torch.cat([t.flatten() for t in m.q_net.parameters()]) for m in (plain, shifted, again))
    assert torch.equal(s, g)
    assert not torch.equal(p, s)
    assert shifted.augment is not None and plain.augment is None


def test_augmenting_runs_the_python_update():
    """The C++ update (native) has no augmentation: asking for a shift resolves native off."""
    assert get_preset("paper", augment_shift=2).resolved().native is False
