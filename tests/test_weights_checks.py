"""Weights that are sane or refused, by every loader (an --agent file, an --init-from trunk, the authors' HDF5,
the ONNX export and an ONNX agent): the keys, shapes and dtypes the network expects (no silent cast), batch
norm variances > 0, and finite outputs on a blank and a random frame. The refusal names the file and the tensor.
Needs no ../shared: the files are written here from fresh networks."""
from __future__ import annotations

import os
import re

import h5py
import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file
from test_input_validation import _write_keras_file, assert_refused, run_cli

from mjfrontal.agents import KerasWeightsError, TableINet, load_keras_weights, make_agent
from mjfrontal.agents.init_from import load_trunk, trunk_tensors
from mjfrontal.agents.pose import save_pose_net
from mjfrontal.agents.qnet import save_qnet
from mjfrontal.agents.rates import save_rate_net
from mjfrontal.agents.weights import WeightsError, read_metadata
from mjfrontal.training import get_preset, train_dqn

pytestmark = pytest.mark.usefixtures("one_thread")

SAVES = [(save_qnet, 5), (save_pose_net, 2), (save_rate_net, 2)]
IDS = ["dqn", "pose", "rates"]


def _negative_variance(t):
    t["features.5.running_var"] = t["features.5.running_var"].clone()
    t["features.5.running_var"][3] = -1.0
    return "'features.5.running_var' holds 1 batch norm variance(s) <= 0 of 32 (smallest -1.0)"


def _int32_weight(t):
    t["features.0.weight"] = (t["features.0.weight"] * 100).to(torch.int32)
    return "'features.0.weight' is torch.int32, the Table I network of N outputs expects torch.float32 (not cast)"


def _missing_bias(t):
    del t["features.0.bias"]
    return "missing tensor(s) 'features.0.bias' of the Table I network"


def _misshaped(t):
    t["head.2.weight"] = t["head.2.weight"][:, :100].contiguous()
    return "'head.2.weight' has shape (64, 100), the Table I network of N outputs expects (64, 128)"


def _extra(t):
    t["head.9.weight"] = torch.zeros(3)
    return "unexpected tensor(s) 'head.9.weight', not part of the Table I network"


def _overflow(t):
    t["head.0.weight"] = torch.full_like(t["head.0.weight"], 3e38)  # finite, but 256 of them sum to inf
    return "the network's outputs are not finite on a blank frame; first at layer 'head.0'"


FAULTS = [_negative_variance, _int32_weight, _missing_bias, _misshaped, _extra, _overflow]


def _hostile(save, n_outputs, fault, folder) -> tuple[str, str]:
    """A file of ``save``'s format with ``fault`` done to its tensors; (its path, the message expected)."""
    good = save(TableINet(n_outputs), folder / "good.safetensors")
    tensors = load_file(str(good))
    message = fault(tensors).replace("N outputs", f"{n_outputs} outputs")
    bad = folder / "bad.safetensors"
    save_file(tensors, str(bad), metadata=read_metadata(good))
    return str(bad), f"{bad}: " + ("tensor " if message.startswith("'") else "") + message


@pytest.mark.parametrize("save, n_outputs", SAVES, ids=IDS)
@pytest.mark.parametrize("fault", FAULTS, ids=[f.__name__.strip("_") for f in FAULTS])
def test_hostile_weights_are_refused_by_every_loader(save, n_outputs, fault, tmp_path):
    make_agent(str(save(TableINet(n_outputs), tmp_path / "clean.safetensors")))  # the clean file loads
    bad, message = _hostile(save, n_outputs, fault, tmp_path)
    with pytest.raises(WeightsError, match=re.escape(message)):
        make_agent(bad)  # --agent
    with pytest.raises(WeightsError, match=re.escape(message)):
        trunk_tensors(bad)  # --init-from and the main job's pose trunk


def test_a_hostile_init_from_is_refused_before_the_run_folder(synthetic_faces, tmp_path):
    bad, message = _hostile(save_qnet, 5, _negative_variance, tmp_path)
    config = get_preset("smoke", init_from=bad, total_steps=50, eval_episodes=1)
    with pytest.raises(WeightsError, match=re.escape(message)):
        train_dqn(config, synthetic_faces, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()
    from mjfrontal.agents.network import TableINet as Net  # an extractor of the trunk's layout: the real one fits
    net = Net(5)
    extractor = torch.nn.Module()
    extractor.features, extractor.hidden = net.features, torch.nn.Sequential(*net.head[:4])
    bad, message = _hostile(save_qnet, 5, _missing_bias, tmp_path)
    with pytest.raises(WeightsError, match=re.escape(message)):
        load_trunk(extractor, bad)


def test_cli_names_the_file_and_the_tensor(tmp_path):
    bad, message = _hostile(save_qnet, 5, _negative_variance, tmp_path)
    assert_refused(run_cli("evaluate", "--agent", bad), message)


def _edit_keras(path, key, change) -> None:
    with h5py.File(path, "r+") as f:
        group = f["model_weights"]
        value = change(np.asarray(group[key]))
        del group[key]
        group.create_dataset(key, data=value)


@pytest.mark.parametrize("key, change, message", [
    ("batch_norm_layer_2/batch_norm_layer_2/moving_variance:0", lambda v: v * 0 - 1,
     "tensor 'batch_norm_layer_2/batch_norm_layer_2/moving_variance:0' holds 32 batch norm variance(s) <= 0"),
    ("conv_layer_1/conv_layer_1/kernel:0", lambda v: (v * 100).astype(np.int32),
     "weight 'conv_layer_1/conv_layer_1/kernel:0' is int32, expected float32 (not cast)"),
    ("rl_fc_1/rl_fc_1/kernel:0", lambda v: np.full_like(v, 3e38),
     "the network's outputs are not finite on a blank frame; first at layer 'head.2'"),
], ids=["variance", "int32", "overflow"])
def test_hostile_keras_weights_are_refused(key, change, message, tmp_path):
    path = tmp_path / "hostile.model"
    _write_keras_file(path)
    load_keras_weights(path)  # the clean layout loads
    _edit_keras(path, key, change)
    with pytest.raises(KerasWeightsError, match=re.escape(f"{path}: {message}")):
        make_agent(f"keras:{path}")


def _deploy():
    if os.environ.get("CI") == "true":  # CI installs the deploy extra: there a missing one fails
        import onnx
        import onnxruntime  # noqa: F401
    else:
        onnx = pytest.importorskip("onnx")
        pytest.importorskip("onnxruntime")
    return onnx


def test_onnx_export_and_load_refuse_weights_that_overflow(tmp_path):
    onnx = _deploy()
    from onnx import numpy_helper

    from mjfrontal.deploy import OnnxAgent, export_onnx

    agent = make_agent(str(save_qnet(TableINet(5), tmp_path / "q.safetensors")))
    path = export_onnx(agent, tmp_path / "q.onnx")
    OnnxAgent(path)  # the clean export loads
    with torch.no_grad():
        agent.net.head[2].weight.fill_(3e38)  # an agent built in code: only the export's probe sees it
    with pytest.raises(ValueError, match=re.escape("D-RL q.safetensors: the network's outputs are not finite on a "
                                                   "blank frame; first at layer 'head.2'")):
        export_onnx(agent, tmp_path / "overflow.onnx")
    assert not (tmp_path / "overflow.onnx").exists()
    model = onnx.load(str(path))
    for init in model.graph.initializer:  # every dense weight: finite, but the product overflows
        array = numpy_helper.to_array(init)
        if array.ndim == 2:
            init.CopyFrom(numpy_helper.from_array(np.full_like(array, 3e38), init.name))
    onnx.save(model, str(tmp_path / "bad.onnx"))
    with pytest.raises(ValueError, match=re.escape(f"{tmp_path / 'bad.onnx'}: the network's outputs are not finite "
                                                   "on a blank frame")):
        make_agent(str(tmp_path / "bad.onnx"))


@pytest.mark.parametrize("save, n_outputs", SAVES, ids=IDS)
def test_the_trunk_checks_leave_torchs_rng_as_it_was(save, n_outputs, tmp_path):
    """load_trunk runs after the model is seeded: building the network its checks need must not draw from the
    run's RNG (the DrQ shift and the rest of the run would change)."""
    path = save(TableINet(n_outputs), tmp_path / "trunk.safetensors")
    torch.manual_seed(0)
    expected = torch.rand(4)
    torch.manual_seed(0)
    trunk_tensors(path)
    assert torch.equal(torch.rand(4), expected)
