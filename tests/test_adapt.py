"""AdaBN: a network's batch norm statistics re-estimated on unlabeled target images, every weight kept."""
import numpy as np
import pytest
import torch

from mjfrontal.agents.adapt import adapt_batch_norm
from mjfrontal.agents.network import TableINet
from mjfrontal.agents.qnet import rgb01_preprocess


def test_statistics_are_the_target_images_and_weights_stay(synthetic_faces):
    torch.manual_seed(0)
    net = TableINet().eval()
    images = np.asarray(synthetic_faces.crops[:4]).reshape(-1, 64, 64, 3)
    adapted = adapt_batch_norm(net, images, rgb01_preprocess)
    x = rgb01_preprocess(torch.from_numpy(images))
    conv, bn = adapted.features[0], adapted.features[1]
    with torch.no_grad():
        out = conv(x)
    torch.testing.assert_close(bn.running_mean, out.mean(dim=(0, 2, 3)), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(bn.running_var, out.var(dim=(0, 2, 3), unbiased=True), rtol=1e-4, atol=1e-5)
    before, after = net.state_dict(), adapted.state_dict()
    for name, value in before.items():
        if "running" not in name and "num_batches" not in name:
            assert torch.equal(value, after[name]), name  # the weights, untouched
    assert not torch.equal(before["features.1.running_mean"], after["features.1.running_mean"])
    assert not adapted.training and bn.momentum == net.features[1].momentum
    # in eval mode the adapted network centres these images' features at its first batch norm on its bias
    with torch.no_grad():
        normed = bn(out)
    torch.testing.assert_close(normed.mean(dim=(0, 2, 3)), bn.bias.detach(), rtol=0, atol=1e-3)


def test_bad_images_are_refused():
    with pytest.raises(ValueError, match="uint8 images"):
        adapt_batch_norm(TableINet(), np.zeros((3, 64, 64, 3), np.float32), rgb01_preprocess)
    with pytest.raises(ValueError, match="N >= 2"):
        adapt_batch_norm(TableINet(), np.zeros((1, 64, 64, 3), np.uint8), rgb01_preprocess)
