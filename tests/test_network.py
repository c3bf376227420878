"""The Table I network and the import of the authors' Keras weights."""
import h5py
import numpy as np
import pytest
import torch

from mjfrontal.agents import KerasWeightsError, TableINet, count_parameters, keras_agent, load_keras_weights
from mjfrontal.agents.network import KERAS_BGR_MEAN


def test_table_i_shapes_and_size():
    net = TableINet().eval()
    assert count_parameters(net) == 66053 and count_parameters(net) < 70_000
    shapes, x = [], torch.zeros(2, 3, 64, 64)
    for layer in net.features:
        x = layer(x)
        if isinstance(layer, torch.nn.MaxPool2d):
            shapes.append(tuple(x.shape[1:]))
    assert shapes == [(16, 15, 15), (32, 6, 6), (64, 2, 2)]  # Table I: 15x15x16, 6x6x32, 2x2x64
    assert net(torch.zeros(2, 3, 64, 64)).shape == (2, 5)


def _keras_forward(f: h5py.File, x_hwc: np.ndarray) -> np.ndarray:
    """The authors' network evaluated the Keras way, channel-last, in float64 numpy."""
    w = lambda layer, name: np.asarray(f[f"{layer}/{layer}/{name}:0"], np.float64)  # noqa: E731
    for i, stride in ((1, 2), (2, 1), (3, 1)):
        k = w(f"conv_layer_{i}", "kernel")
        win = np.lib.stride_tricks.sliding_window_view(x_hwc, k.shape[:2], axis=(0, 1))[::stride, ::stride]
        x_hwc = np.einsum("ijcab,abcd->ijd", win, k) + w(f"conv_layer_{i}", "bias")
        bn = f"batch_norm_layer_{i}"
        x_hwc = ((x_hwc - w(bn, "moving_mean")) / np.sqrt(w(bn, "moving_variance") + 1e-3) * w(bn, "gamma")
                 + w(bn, "beta"))
        x_hwc = np.maximum(x_hwc, 0)
        h, wd = x_hwc.shape[0] // 2 * 2, x_hwc.shape[1] // 2 * 2
        x_hwc = x_hwc[:h, :wd].reshape(h // 2, 2, wd // 2, 2, -1).max(axis=(1, 3))
    v = x_hwc.reshape(-1)
    v = np.maximum(v @ w("regression_fc_1", "kernel") + w("regression_fc_1", "bias"), 0)
    v = np.maximum(v @ w("rl_fc_1", "kernel") + w("rl_fc_1", "bias"), 0)
    return v @ w("rl_fc_2", "kernel") + w("rl_fc_2", "bias")


def test_imported_weights_match_keras_semantics(reference_model, faces):
    agent = keras_agent(str(reference_model))
    with h5py.File(reference_model, "r") as f:
        for series, tilt, pan in ((0, 0, 0), (25, -30, 60), (12, 60, -90)):
            obs = np.asarray(faces.crop(series, tilt, pan))
            expected = _keras_forward(f, obs[:, :, ::-1].astype(np.float64) - np.array(KERAS_BGR_MEAN))
            np.testing.assert_allclose(agent.q_values(obs), expected, rtol=1e-4, atol=1e-4)


def test_bad_weight_files(tmp_path):
    with pytest.raises(KerasWeightsError, match="not found"):
        load_keras_weights(tmp_path / "missing.model")
    (tmp_path / "junk.model").write_bytes(b"junk")
    with pytest.raises(KerasWeightsError, match="junk.model: not an HDF5 file"):
        load_keras_weights(tmp_path / "junk.model")


def test_a_cut_copy_of_the_authors_weights_names_the_missing_weight(tmp_path, reference_model):
    with h5py.File(reference_model, "r") as src, h5py.File(tmp_path / "cut.model", "w") as dst:
        for layer in ("conv_layer_1", "conv_layer_2"):
            src.copy(layer, dst)
    with pytest.raises(KerasWeightsError, match="missing weight 'conv_layer_3/conv_layer_3/kernel:0'"):
        load_keras_weights(tmp_path / "cut.model")
