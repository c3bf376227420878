"""Inputs that used to be accepted but wrong are refused with one clear error: non-finite weights in every
format we load (checkpoints and --init-from trunks included), a missing optional extra, out-of-range targets
and shots, bad CLI and training-script numbers, config fields that are not finite or out of range, and env
inputs that Gymnasium's conventions do not take (bool actions, fractional series, batched continuous actions).

Everything runs on the built-in procedural heads (lookup backend), so it needs no ../shared."""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from safetensors.torch import load_file, save_file
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from mjfrontal.agents import KerasWeightsError, OracleAgent, TableINet, load_keras_weights, make_agent
from mjfrontal.agents.init_from import load_trunk
from mjfrontal.agents.keras_import import _BNS, _CONVS, _DENSES
from mjfrontal.agents.pose import PoseConfig, PoseControllerAgent, save_pose_net
from mjfrontal.agents.qnet import save_qnet
from mjfrontal.agents.rates import save_rate_net
from mjfrontal.agents.weights import WeightsError, check_finite
from mjfrontal.data.cache import seal
from mjfrontal.data.grid import PAN_RANGE, TILT_RANGE
from mjfrontal.envs import FrontalShotContinuousEnv, FrontalShotEnv
from mjfrontal.training import CheckpointError, DQNConfig, get_preset, train_dqn
from mjfrontal.training.checkpoint import load_checkpoint
from mjfrontal.training.dqn import make_env, make_model
from mjfrontal.training.ppo import PPO_PRESETS, PPOConfig, make_ppo, make_vec_env, train_ppo

pytestmark = pytest.mark.usefixtures("one_thread")

OUT_OF_RANGE = [(TILT_RANGE[1] + 140, 0.0), (TILT_RANGE[0] - 1, 0.0), (0.0, PAN_RANGE[1] + 1),
                (0.0, PAN_RANGE[0] - 0.5), (float("nan"), 0.0), (0.0, float("inf"))]


# ---- the command line, run as a user runs it -------------------------------------------------------------

def run_cli(*args: str, hide: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    """``python -m mjfrontal.cli ARGS``; ``hide``: third-party modules made unimportable first, as on a
    machine without them (the interpreter's own ``sys.modules[name] = None`` convention)."""
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    env.pop("MJFRONTAL_HPID", None)
    if hide:
        code = ("import runpy, sys\n" + "".join(f"sys.modules[{m!r}] = None\n" for m in hide)
                + "runpy.run_module('mjfrontal.cli', run_name='__main__', alter_sys=True)")
        cmd = [sys.executable, "-c", code, *args]
    else:
        cmd = [sys.executable, "-m", "mjfrontal.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600, check=False)


def assert_refused(result: subprocess.CompletedProcess, message: str, one_line: bool = True) -> None:
    """Exit code 2 and ``message`` on stderr's last line, no traceback (argparse prints its usage above
    its error line; our own errors print the error line alone)."""
    assert "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and lines and message in lines[-1], result.stderr
    if one_line:
        assert len(lines) == 1, result.stderr


@pytest.mark.parametrize("command, args, message", [
    ("evaluate", ["--agent", "oracle", "--target", "200", "0"], "argument --target: tilt must be in [-60, 60], got 200"),
    ("evaluate", ["--agent", "oracle", "--target", "nan", "0"], "argument --target: tilt must be finite, got nan"),
    ("evaluate", ["--agent", "oracle", "--target", "0", "-91"], "argument --target: pan must be in [-90, 90], got -91"),
    ("video", ["--agent", "oracle", "--target", "0", "inf"], "argument --target: pan must be finite, got inf"),
    ("train", ["--target", "200", "0"], "argument --target/--shot: tilt must be in [-60, 60], got 200"),
    ("train", ["--shot", "0", "nan"], "argument --target/--shot: pan must be finite, got nan"),  # the old flag
])
def test_cli_refuses_targets_off_the_grid(command, args, message):
    assert_refused(run_cli(command, *args), message, one_line=False)


@pytest.mark.parametrize("command, args, message", [
    ("evaluate", ["--episodes", "0"], "argument --episodes: expected an integer >= 1, got '0'"),
    ("evaluate", ["--steps", "-3"], "argument --steps: expected an integer >= 1, got '-3'"),
    ("evaluate", ["--seed", "-1"], "argument --seed: expected an integer seed in [0, 4294967295], got '-1'"),
    ("evaluate", ["--head-speed", "nan"], "argument --head-speed: expected a finite number >= 0, got 'nan'"),
    ("track", ["--head-speed", "2", "-1"], "argument --head-speed: expected a finite number >= 0, got '-1'"),
    ("track", ["--seed", "4294967296"], "argument --seed: expected an integer seed in [0, 4294967295]"),
    ("video", ["--fps", "0"], "argument --fps: expected an integer >= 1, got '0'"),
    ("train", ["--total-steps", "0"], "argument --total-steps: expected an integer >= 1, got '0'"),
    ("train", ["--seed", "2.5"], "argument --seed: expected an integer seed in [0, 4294967295], got '2.5'"),
    ("sweep", ["--seed-list", "1", "-2"], "argument --seed-list: expected an integer seed in [0, 4294967295]"),
])
def test_cli_refuses_bad_numbers(command, args, message):
    agent = ["--agent", "oracle"] if command in ("evaluate", "track", "video") else []
    assert_refused(run_cli(command, *agent, *args), message, one_line=False)


def test_cli_takes_a_target_at_the_grid_corner(synthetic_faces, cache_dir, tmp_path):
    result = run_cli("evaluate", "--agent", "oracle", "--dataset", "synthetic", "--cache-dir", str(cache_dir),
                     "--backend", "lookup", "--episodes", "2", "--steps", "3", "--split", "test",
                     "--target", str(TILT_RANGE[1]), str(PAN_RANGE[0]), "--json", str(tmp_path / "e.json"))
    assert result.returncode == 0, result.stderr
    assert json.loads((tmp_path / "e.json").read_text())["protocol"]["target"] == [TILT_RANGE[1], PAN_RANGE[0]]


@pytest.mark.parametrize("command, args, hide, message", [
    ("evaluate", ["--agent", "x.onnx"], ("onnxruntime",),
     "an ONNX agent needs onnxruntime, which is not installed: pip install 'mjfrontal[deploy]'"),
    ("evaluate", ["--agent", "x.onnx"], ("onnx",),
     "an ONNX agent needs onnx, which is not installed: pip install 'mjfrontal[deploy]'"),
    ("export-onnx", ["--agent", "models/dqn-default-synthetic.safetensors", "--out", "OUT/q.onnx"], ("onnx",),
     "the ONNX export needs onnx, which is not installed: pip install 'mjfrontal[deploy]'"),
    ("sweep", ["--preset", "smoke", "--seeds", "1", "--out", "OUT/sweep"], ("ray",),
     "the sweep needs ray, which is not installed: pip install 'mjfrontal[sweep]'"),
])
def test_cli_names_the_missing_extra(command, args, hide, message, tmp_path):
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    args = [os.path.join(repo, a) if a.startswith("models/") else a.replace("OUT", str(tmp_path)) for a in args]
    if command == "evaluate":  # an ONNX file that exists: the missing package is the only fault
        args[1] = str(tmp_path / "x.onnx")
        (tmp_path / "x.onnx").write_bytes(b"not reached")
    result = run_cli(command, *args, hide=hide)
    assert_refused(result, message)
    assert result.stderr.startswith(f"mjfrontal {command}: error: ")
    assert not list(tmp_path.glob("q.onnx")) and not (tmp_path / "sweep").exists()


def test_cli_refuses_non_finite_weights(tmp_path):
    net = TableINet(5)
    with torch.no_grad():
        net.features[0].weight[0, 0, 0, 0] = float("nan")
    path = save_qnet(net, tmp_path / "nan.safetensors")
    assert_refused(run_cli("evaluate", "--agent", str(path)),
                   f"{path}: tensor 'features.0.weight' holds 1 NaN and 0 infinite value(s)")


# ---- non-finite weights, every format --------------------------------------------------------------------

def _poisoned(n_outputs: int, value: float) -> TableINet:
    net = TableINet(n_outputs)
    with torch.no_grad():
        net.head[-1].bias[1] = value
    return net


@pytest.mark.parametrize("save, n_outputs", [(save_qnet, 5), (save_pose_net, 2), (save_rate_net, 2)],
                         ids=["dqn", "pose", "rates"])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_safetensors_with_non_finite_tensors_are_refused(save, n_outputs, value, tmp_path):
    good = save(TableINet(n_outputs), tmp_path / "good.safetensors")
    make_agent(str(good))  # the same file, finite, loads
    bad = save(_poisoned(n_outputs, value), tmp_path / "bad.safetensors")
    with pytest.raises(WeightsError, match=re.escape(str(bad)) + rf": tensor 'head.4.bias' holds .* of {n_outputs}; "):
        make_agent(str(bad))


def test_check_finite_is_shared_and_skips_integer_tensors(tmp_path):
    class CheckpointLike(ValueError):
        pass

    tensors = {"steps": torch.tensor([2**40]), "mask": torch.tensor([True]), "w": torch.zeros(3, dtype=torch.bfloat16)}
    check_finite(tensors, tmp_path / "model.safetensors", CheckpointLike)
    tensors["w"][1] = float("inf")
    with pytest.raises(CheckpointLike, match=r"model.safetensors: tensor 'w' holds 0 NaN and 1 infinite value"):
        check_finite(tensors, tmp_path / "model.safetensors", CheckpointLike)


def _write_keras_file(path, poison: str | None = None) -> None:
    """An HDF5 file in the layout of the authors' Keras 2 full-model save (model_weights/<layer>/<layer>/
    <weight>:0, Keras' HWIO kernels), with TableINet's shapes; ``poison``: the key given a NaN."""
    net = TableINet()
    convs = [m for m in net.features if isinstance(m, torch.nn.Conv2d)]
    bns = [m for m in net.features if isinstance(m, torch.nn.BatchNorm2d)]
    denses = [m for m in net.head if isinstance(m, torch.nn.Linear)]
    weights = {}
    for name, conv in zip(_CONVS, convs, strict=True):
        weights[f"{name}/{name}/kernel:0"] = conv.weight.detach().numpy().transpose(2, 3, 1, 0)
        weights[f"{name}/{name}/bias:0"] = conv.bias.detach().numpy()
    for name, bn in zip(_BNS, bns, strict=True):
        n = bn.num_features
        for key, value in (("gamma", np.ones(n)), ("beta", np.zeros(n)), ("moving_mean", np.zeros(n)),
                           ("moving_variance", np.ones(n))):
            weights[f"{name}/{name}/{key}:0"] = value.astype(np.float32)
    for name, dense in zip(_DENSES, denses, strict=True):
        weights[f"{name}/{name}/kernel:0"] = dense.weight.detach().numpy().T
        weights[f"{name}/{name}/bias:0"] = dense.bias.detach().numpy()
    with h5py.File(path, "w") as f:
        group = f.create_group("model_weights")
        for key, value in weights.items():
            value = np.array(value, dtype=np.float32)
            if key == poison:
                value.flat[value.size // 2] = np.nan
            group.create_dataset(key, data=value)


@pytest.mark.parametrize("poison", ["conv_layer_2/conv_layer_2/kernel:0",
                                    "batch_norm_layer_1/batch_norm_layer_1/moving_variance:0",
                                    "rl_fc_2/rl_fc_2/bias:0"])
def test_keras_hdf5_with_nan_is_refused(poison, tmp_path):
    _write_keras_file(tmp_path / "clean.model")
    load_keras_weights(tmp_path / "clean.model")  # the layout is right: only the NaN makes the difference
    _write_keras_file(tmp_path / "hostile.model", poison)
    with pytest.raises(KerasWeightsError, match=rf"hostile.model: tensor '{poison}' holds 1 NaN"):
        make_agent(f"keras:{tmp_path / 'hostile.model'}")


def test_onnx_with_non_finite_initializer_is_refused(tmp_path):
    if os.environ.get("CI") == "true":  # CI installs the deploy extra: there a missing one fails
        import onnx
        import onnxruntime  # noqa: F401
    else:
        onnx = pytest.importorskip("onnx")
        pytest.importorskip("onnxruntime")
    from onnx import numpy_helper

    from mjfrontal.deploy import OnnxAgent, export_onnx

    path = export_onnx(make_agent(str(save_qnet(TableINet(5), tmp_path / "q.safetensors"))), tmp_path / "q.onnx")
    OnnxAgent(path)  # the clean export loads
    model = onnx.load(str(path))
    init = max(model.graph.initializer, key=lambda t: numpy_helper.to_array(t).size)
    array = numpy_helper.to_array(init).copy()
    array.flat[3] = np.inf
    init.CopyFrom(numpy_helper.from_array(array, init.name))
    onnx.save(model, str(tmp_path / "bad.onnx"))
    with pytest.raises(ValueError, match=re.escape(f"bad.onnx: tensor 'initializer {init.name}' holds 0 NaN and 1 infinite")):
        make_agent(str(tmp_path / "bad.onnx"))


# ---- targets and shots -----------------------------------------------------------------------------------

@pytest.mark.parametrize("target", OUT_OF_RANGE)
def test_targets_off_the_grid_are_refused_everywhere(target, synthetic_faces):
    axis = "tilt" if not (TILT_RANGE[0] <= target[0] <= TILT_RANGE[1]) else "pan"
    match = rf"target {axis} must be (in|finite)"
    for env_class in (FrontalShotEnv, FrontalShotContinuousEnv):
        with pytest.raises(ValueError, match=match):
            env_class(faces=synthetic_faces, backend="lookup", target=target)
    for spec in ("stay", "oracle"):
        with pytest.raises(ValueError, match=match):
            make_agent(spec, target)
    with pytest.raises(ValueError, match=match):
        OracleAgent(target)
    with pytest.raises(ValueError, match=match):
        PoseControllerAgent(TableINet(2), target=target)
    with pytest.raises(ValueError, match=rf"invalid DQN config: target {axis} must be"):
        get_preset("smoke", target=target)
    with pytest.raises(ValueError, match=rf"target {axis} must be"):  # (the field's old name, in older run folders)
        DQNConfig.from_dict({"shot": list(target)})


@pytest.mark.parametrize("target", [(1,), (1, 2, 3), 0.0, "ab", (True, 0), ("15", 0)])
def test_targets_that_are_no_pair_of_numbers(target, synthetic_faces):
    with pytest.raises(TypeError, match="target"):
        FrontalShotEnv(faces=synthetic_faces, backend="lookup", target=target)
    with pytest.raises(ValueError, match="target"):  # the config gathers its faults into one ValueError
        get_preset("smoke", target=target)


def test_targets_on_the_grid_ranges_are_taken(synthetic_faces):
    corner = (TILT_RANGE[0], PAN_RANGE[1])
    env = FrontalShotContinuousEnv(faces=synthetic_faces, backend="lookup", target=np.array(corner))
    assert env.target == corner and type(env.target[0]) is float
    assert get_preset("smoke", target=[np.int64(15), -30]).target == (15.0, -30.0)
    assert make_agent("oracle", corner).target == corner


# ---- env inputs, by Gymnasium's conventions --------------------------------------------------------------

@pytest.fixture
def discrete(synthetic_faces):
    env = FrontalShotEnv(faces=synthetic_faces, backend="lookup")
    yield env
    env.close()


@pytest.fixture
def continuous(synthetic_faces):
    env = FrontalShotContinuousEnv(faces=synthetic_faces, backend="lookup")
    yield env
    env.close()


@pytest.mark.parametrize("action", [True, False, np.True_, 1.0, np.float32(2), np.array([1]), "1", None])
def test_discrete_actions_of_the_wrong_type(discrete, action):
    discrete.reset(seed=0)
    with pytest.raises(TypeError, match=r"action must be an integer in \[0, 4\]"):
        discrete.step(action)


@pytest.mark.parametrize("action", [5, -1, np.int64(7)])
def test_discrete_actions_out_of_range(discrete, action):
    discrete.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be an integer in \[0, 4\]"):
        discrete.step(action)


def test_numpy_integer_actions_act_as_ints(discrete):
    """SB3 passes np.int64 (and its predict a 0-d array); every integer type is the same move."""
    def run(convert):
        discrete.reset(options={"series": 3, "tilt": 0, "pan": 0})
        return [(info["tilt"], info["pan"]) for info in (discrete.step(convert(a))[4] for a in (1, 4, 4, 2, 3, 0))]

    expected = run(int)
    for convert in (np.int64, np.int32, np.uint8, np.array):
        assert run(convert) == expected


@pytest.mark.parametrize("options, error, message", [
    ({"series": 2.7}, TypeError, "reset option 'series' must be an integer, got 2.7"),
    ({"series": 2.0}, TypeError, "reset option 'series' must be an integer, got 2.0"),
    ({"series": True}, TypeError, "reset option 'series' must be an integer, got True"),
    ({"series": "2"}, TypeError, "reset option 'series' must be an integer, got '2'"),
    ({"series": 10_000}, ValueError, "reset option 'series' must be in"),
    ({"tilt": False}, TypeError, "reset option 'tilt' must be a real number, got False"),
    ({"pan": "15"}, TypeError, "reset option 'pan' must be a real number, got '15'"),
    ({"tilt": float("nan")}, ValueError, "reset option 'tilt' must be finite"),
])
def test_bad_reset_options(discrete, continuous, options, error, message):
    for env in (discrete, continuous):
        with pytest.raises(error, match=message):
            env.reset(options=options)


def test_reset_poses_off_the_grid(discrete, continuous):
    with pytest.raises(ValueError, match="reset option 'tilt' must be one of the grid values"):
        discrete.reset(options={"tilt": 2.7})
    with pytest.raises(ValueError, match=r"reset option 'pan' must be in \[-90, 90\]"):
        continuous.reset(options={"pan": -90.5})


def test_reset_options_of_numpy_types(discrete, continuous):
    _, info = discrete.reset(options={"series": np.int64(5), "tilt": np.float64(15.0), "pan": np.int32(-45)})
    assert (info["series"], info["tilt"], info["pan"]) == (5, 15, -45)
    _, info = continuous.reset(options={"series": np.uint8(4), "tilt": np.float32(12.5), "pan": 7})
    assert (info["series"], info["tilt"], info["pan"]) == (4, 12.5, 7.0)


@pytest.mark.parametrize("kwargs, error, message", [
    ({"series": (1, 2.7)}, TypeError, "series index must be an integer, got 2.7"),
    ({"max_episode_steps": 2.5}, TypeError, "max_episode_steps must be an integer >= 1, got 2.5"),
    ({"max_episode_steps": 0}, ValueError, "max_episode_steps must be an integer >= 1, got 0"),
])
def test_bad_constructor_numbers(synthetic_faces, kwargs, error, message):
    for env_class in (FrontalShotEnv, FrontalShotContinuousEnv):
        with pytest.raises(error, match=message):
            env_class(faces=synthetic_faces, backend="lookup", **kwargs)


@pytest.mark.parametrize("kwargs, message", [
    ({"rate_max": float("nan")}, "rate_max must be finite"), ({"decision_period": 0}, "must be > 0"),
    ({"bonus_deadband": -1e-3}, "bonus_deadband must be in"), ({"rate_max": float("inf")}, "rate_max must be finite"),
])
def test_bad_continuous_constructor_numbers(synthetic_faces, kwargs, message):
    with pytest.raises(ValueError, match=message):
        FrontalShotContinuousEnv(faces=synthetic_faces, backend="lookup", **kwargs)


@pytest.mark.parametrize("action, error, message", [
    (np.zeros((1, 2), np.float32), ValueError, r"of shape \(2,\), got shape \(1, 2\)"),
    (np.zeros((2, 1), np.float32), ValueError, r"of shape \(2,\), got shape \(2, 1\)"),
    (np.zeros(1, np.float32), ValueError, r"got shape \(1,\)"),
    (0.5, ValueError, r"got shape \(\)"),
    ([[0.1], [0.1, 0.2]], ValueError, "action must be 2 finite numbers"),
    (np.array([True, False]), TypeError, "got dtype bool"),
    ([0.5, None], TypeError, "got dtype object"),
    (np.array([0.5 + 1j, 0]), TypeError, "got dtype complex128"),
    (np.array([np.nan, 0.0]), ValueError, "2 finite numbers"),
])
def test_bad_continuous_actions(continuous, action, error, message):
    continuous.reset(seed=0)
    with pytest.raises(error, match=message):
        continuous.step(action)


def test_continuous_actions_of_any_real_dtype_act_alike(continuous):
    def run(action):
        continuous.reset(options={"series": 1, "tilt": 0.0, "pan": 0.0})
        return [continuous.step(action)[4]["pan"] for _ in range(2)]

    expected = run(np.array([0.25, -0.5], np.float32))
    assert run([0.25, -0.5]) == expected and run(np.array([0.25, -0.5])) == expected
    assert run(np.array([0, 1], np.int64)) == run(np.array([0.0, 1.0], np.float32))


def test_env_checkers_pass(discrete, continuous):
    for env in (discrete, continuous):
        check_env(env)
        sb3_check_env(env, warn=True)


# ---- checkpoints and --init-from: non-finite values refused, naming the file and the tensor ------------

@pytest.fixture(scope="module")
def checkpoint(synthetic_faces, tmp_path_factory):
    """A smoke run's checkpoint after 50 updates since the target's last copy (step 150, an episode
    boundary): its target cache holds valid and invalid entries."""
    out = tmp_path_factory.mktemp("run")
    config = get_preset("smoke", total_steps=150, torch_threads=1, eval_episodes=2)
    train_dqn(config, synthetic_faces, out, progress=False)
    return config.resolved(), out / "checkpoints" / "step_0000150"


def _copy_checkpoint(checkpoint, tmp_path):
    ckpt = tmp_path / checkpoint[1].name
    shutil.copytree(checkpoint[1], ckpt)
    return ckpt


def _resume(config, faces, ckpt):
    env = make_env(config, faces)
    try:
        model = make_model(config, env)
        load_checkpoint(model, ckpt)
        return model
    finally:
        env.close()


def _reseal(ckpt) -> None:
    """Record the checkpoint's edited files in its meta.json, as a hostile hand would: past the checksums, the
    value checks must still refuse what they hold."""
    seal(ckpt, json.loads((ckpt / "meta.json").read_text())["meta"])


def _poison_safetensors(path, value: float) -> str:
    tensors = load_file(str(path))
    name = next(k for k, v in sorted(tensors.items()) if v.is_floating_point() and v.numel() > 1)
    tensors[name].view(-1)[1] = value
    save_file(tensors, str(path))
    _reseal(path.parent)
    return name


def _rewrite_npz(path, **changes) -> None:
    with np.load(path, allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    for name, change in changes.items():
        change(arrays[name], arrays)
    np.savez(path, **arrays)
    _reseal(path.parent)


@pytest.mark.parametrize("file", ["model.safetensors", "optimizer.safetensors"])
@pytest.mark.parametrize("value", [float("nan"), -float("inf")])
def test_checkpoint_weights_with_non_finite_tensors_are_refused(checkpoint, synthetic_faces, tmp_path, file, value):
    config, _ = checkpoint
    ckpt = _copy_checkpoint(checkpoint, tmp_path)
    _resume(config, synthetic_faces, ckpt)  # the copy resumes as it is
    name = _poison_safetensors(ckpt / file, value)
    with pytest.raises(CheckpointError, match=re.escape(f"{ckpt / file}: tensor {name!r} holds ")):
        _resume(config, synthetic_faces, ckpt)


def test_a_corrupted_checkpoint_file_keeps_its_message(checkpoint, synthetic_faces, tmp_path):
    config, _ = checkpoint
    ckpt = _copy_checkpoint(checkpoint, tmp_path)
    (ckpt / "optimizer.safetensors").write_bytes(b"\x00" * 64)
    _reseal(ckpt)
    with pytest.raises(CheckpointError, match=re.escape(f"{ckpt / 'optimizer.safetensors'}: corrupted safetensors")):
        _resume(config, synthetic_faces, ckpt)


def _set_reward(rewards, arrays):
    rewards[7, 0] = np.nan


def _poison_valid_entry(q, arrays):
    q[np.flatnonzero(arrays["target_q_valid"])[0], 2] = np.inf


@pytest.mark.parametrize("changes, tensor", [({"rewards": _set_reward}, "rewards"),
                                             ({"target_q": _poison_valid_entry}, "target_q[target_q_valid]")],
                         ids=["reward", "valid-cache-entry"])
def test_checkpoint_replay_with_non_finite_values_is_refused(checkpoint, synthetic_faces, tmp_path, changes, tensor):
    config, _ = checkpoint
    ckpt = _copy_checkpoint(checkpoint, tmp_path)
    _rewrite_npz(ckpt / "replay.npz", **changes)
    with pytest.raises(CheckpointError, match=re.escape(f"{ckpt / 'replay.npz'}: tensor {tensor!r} holds ")):
        _resume(config, synthetic_faces, ckpt)


def test_an_invalid_cache_entry_is_not_checked(checkpoint, synthetic_faces, tmp_path):
    """An invalid entry's value is never read (it is computed again first): whatever it holds resumes."""
    config, _ = checkpoint
    ckpt = _copy_checkpoint(checkpoint, tmp_path)
    with np.load(ckpt / "replay.npz", allow_pickle=False) as data:
        valid = data["target_q_valid"]
    assert valid.any() and not valid.all()
    row = int(np.flatnonzero(~valid)[0])
    _rewrite_npz(ckpt / "replay.npz", target_q=lambda q, arrays: q.__setitem__((row, 0), np.nan))
    model = _resume(config, synthetic_faces, ckpt)
    n = len(valid)  # the filled entries; the rest of the cache is empty
    assert np.array_equal(model._tq_valid[:n], valid) and not model._tq_valid[n:].any()
    assert bool(torch.isnan(model._tq[row, 0]))


def _flip(path, offset: int | None = None) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2 if offset is None else offset] ^= 0x01
    path.write_bytes(bytes(data))


def _edit_step(ckpt) -> None:
    state = json.loads((ckpt / "state.json").read_text())
    state["num_timesteps"] += 50  # valid JSON, a plausible number: another run
    (ckpt / "state.json").write_text(json.dumps(state, indent=1))


@pytest.mark.parametrize("damage, file, message", [
    (lambda c: _flip(c / "model.safetensors"), "model.safetensors", "its sha256 differs from the one recorded"),
    (lambda c: _flip(c / "optimizer.safetensors"), "optimizer.safetensors", "its sha256 differs"),
    (_edit_step, "state.json", "recorded"),
    (lambda c: (c / "replay.npz").write_bytes((c / "replay.npz").read_bytes()[:-100]), "replay.npz",
     "bytes, recorded"),
    (lambda c: (c / "meta.json").unlink(), "meta.json", "missing (the folder holds files but not their record)"),
    (lambda c: (c / "extra.bin").write_bytes(b"x"), "extra.bin", "not in"),
], ids=["flipped-weights", "flipped-optimizer", "edited-step", "truncated-replay", "no-record", "extra-file"])
def test_a_damaged_checkpoint_is_refused_naming_the_file(checkpoint, synthetic_faces, tmp_path, damage, file, message):
    config, _ = checkpoint
    ckpt = _copy_checkpoint(checkpoint, tmp_path)
    damage(ckpt)
    with pytest.raises(CheckpointError, match=re.escape(f"damaged checkpoint: {ckpt / file}: ") + ".*"
                       + re.escape(message)):
        _resume(config, synthetic_faces, ckpt)


def test_a_damaged_checkpoint_offers_the_earlier_intact_one(checkpoint, synthetic_faces, tmp_path):
    config, original = checkpoint
    root = tmp_path / "run" / "checkpoints"
    shutil.copytree(original.parent, root)
    older, latest = sorted(root.iterdir())[-2:]
    _flip(latest / "model.safetensors")
    with pytest.raises(CheckpointError, match=re.escape(f"; {older} is intact: move {latest} away to resume from it")):
        _resume(config, synthetic_faces, latest)
    _resume(config, synthetic_faces, older)  # and it is
    (older / "replay.npz").write_bytes(b"")
    with pytest.raises(CheckpointError, match=r"model.safetensors: its sha256 differs from the one recorded "
                                              r"\(the bytes are damaged\)$"):
        _resume(config, synthetic_faces, latest)  # none is offered when none is intact


def test_a_checkpoint_from_before_checksums_resumes_unchecked(checkpoint, synthetic_faces, tmp_path):
    config, _ = checkpoint
    ckpt = _copy_checkpoint(checkpoint, tmp_path)
    state = json.loads((ckpt / "state.json").read_text())
    del state["sealed"]
    (ckpt / "state.json").write_text(json.dumps(state, indent=1))
    (ckpt / "meta.json").unlink()  # as every checkpoint written before this change
    assert _resume(config, synthetic_faces, ckpt).num_timesteps == 150


def test_a_non_finite_trunk_is_refused_before_the_run_folder(synthetic_faces, tmp_path):
    trunk = save_qnet(_poisoned(5, float("nan")), tmp_path / "trunk.safetensors")
    config = PPO_PRESETS["smoke"].replace(init_from=str(trunk))
    with pytest.raises(WeightsError, match=re.escape(f"{trunk}: tensor 'head.4.bias' holds 1 NaN")):
        train_ppo(config, synthetic_faces, tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()
    env = make_vec_env(PPO_PRESETS["smoke"], synthetic_faces)
    try:
        extractor = make_ppo(PPO_PRESETS["smoke"], env).policy.features_extractor
    finally:
        env.close()
    poisoned = save_qnet(_poisoned_trunk(), tmp_path / "conv.safetensors")
    with pytest.raises(WeightsError, match=re.escape(f"{poisoned}: tensor 'features.0.weight' holds 0 NaN and 1 inf")):
        load_trunk(extractor, poisoned)
    load_trunk(extractor, save_qnet(TableINet(5), tmp_path / "clean.safetensors"))  # a finite one loads


def _poisoned_trunk() -> TableINet:
    net = TableINet(5)
    with torch.no_grad():
        net.features[0].weight[0, 0, 0, 0] = float("inf")
    return net


# ---- configs: every number field finite, of its type, in its range, named ------------------------------

NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("field, value, expected", [
    ("learning_rate", NAN, "a finite number > 0"), ("gamma", NAN, "a finite number in (0, 1]"),
    ("gamma", INF, "a finite number in (0, 1]"), ("huber_delta", -INF, "a finite number > 0"),
    ("rmsprop_alpha", NAN, "a finite number in [0, 1]"), ("rmsprop_eps", NAN, "a finite number >= 0"),
    ("rmsprop_momentum", INF, "a finite number >= 0"), ("bn_momentum", NAN, "a finite number in [0, 1]"),
    ("max_grad_norm", NAN, "a finite number > 0, or None for no clipping"),
    ("max_grad_norm", INF, "a finite number > 0, or None for no clipping"),
    ("exploration_initial_eps", NAN, "a finite number in [0, 1]"),
    ("exploration_final_eps", 1.5, "a finite number in [0, 1]"),
    ("total_steps", NAN, "an integer >= 1"), ("batch_size", 2.5, "an integer >= 1"),
    ("learning_starts", -1, "an integer >= 0"), ("seed", -1, "an integer in [0, 4294967295]"),
    ("torch_threads", 0, "an integer >= 1"), ("learning_rate", "1e-4", "a finite number > 0"),
    ("bf16", 1, "True, False or None for auto"), ("native", "auto", "True, False or None for auto"),
    ("td_thread", None, "True or False"),
])
def test_dqn_config_refuses_bad_numbers(field, value, expected):
    message = f"invalid DQN config: {field}={value!r} (expected {expected})"
    with pytest.raises(ValueError, match=re.escape(message)):
        DQNConfig(**{field: value})
    with pytest.raises(ValueError, match=re.escape(message)):
        DQNConfig.from_dict({field: value})  # a config.json read back on --resume


@pytest.mark.parametrize("field, value, expected", [
    ("learning_rate", NAN, "a finite number > 0"), ("gamma", NAN, "a finite number in (0, 1]"),
    ("gae_lambda", INF, "a finite number in [0, 1]"), ("clip_range", NAN, "a finite number > 0"),
    ("ent_coef", NAN, "a finite number"), ("vf_coef", -INF, "a finite number >= 0"),
    ("max_grad_norm", INF, "a finite number > 0"), ("log_std_init", NAN, "a finite number"),
    ("head_speed", NAN, "a finite number >= 0"), ("n_envs", 1.0, "an integer >= 1"),
    ("seed", 2**32, "an integer in [0, 4294967295]"),
])
def test_ppo_config_refuses_bad_numbers(field, value, expected):
    with pytest.raises(ValueError, match=re.escape(f"invalid PPO config: {field}={value!r} (expected {expected})")):
        PPOConfig(**{field: value})


@pytest.mark.parametrize("field, value, expected", [
    ("epochs", 0, "an integer >= 1"), ("batch_size", 0, "an integer >= 1"), ("lr", NAN, "a finite number > 0"),
    ("lr", 0.0, "a finite number > 0"), ("weight_decay", INF, "a finite number >= 0"),
    ("shift", -1, "an integer >= 0"), ("brightness", NAN, "a finite number in [0, 1]"),
    ("seed", -3, "an integer in [0, 4294967295]"), ("epochs", True, "an integer >= 1"),
])
def test_pose_config_refuses_bad_numbers(field, value, expected):
    with pytest.raises(ValueError, match=re.escape(f"invalid pose regressor config: {field}={value!r} "
                                                   f"(expected {expected})")):
        PoseConfig(**{field: value})
    with pytest.raises(ValueError, match=re.escape("flip='no' (expected True or False)")):
        PoseConfig(flip="no")


def test_configs_gather_every_fault_and_take_the_presets():
    with pytest.raises(ValueError, match=r"learning_rate=nan .*, gamma=nan "):
        DQNConfig(learning_rate=NAN, gamma=NAN)
    for name in ("paper", "default", "smoke"):
        get_preset(name)
    assert DQNConfig(max_grad_norm=None, torch_threads=None, gamma=1, seed=np.int64(3)).gamma == 1
    for preset in PPO_PRESETS.values():
        preset.replace(ent_coef=-0.01, log_std_init=-2.0)
    assert PoseConfig(brightness=0, shift=0, weight_decay=0.0) == PoseConfig(brightness=0.0, shift=0, weight_decay=0)


# ---- the training scripts' numbers, refused by the CLI's argparse types ----------------------------------

def run_script(script: str, *args: str) -> subprocess.CompletedProcess:
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return subprocess.run([sys.executable, os.path.join(repo, "training", script), *args], capture_output=True,
                          text=True, env=env, timeout=600, check=False)


@pytest.mark.parametrize("script, args, message", [
    ("train_continuous.py", ["--total-steps", "0"], "argument --total-steps: expected an integer >= 1, got '0'"),
    ("train_continuous.py", ["--eval-every", "1.5"], "argument --eval-every: expected an integer >= 1, got '1.5'"),
    ("train_continuous.py", ["--eval-episodes", "-2"], "argument --eval-episodes: expected an integer >= 1"),
    ("train_continuous.py", ["--seed", "-1"], "argument --seed: expected an integer seed in [0, 4294967295], got '-1'"),
    ("train_continuous.py", ["--head-speed", "nan"], "argument --head-speed: expected a finite number >= 0, got 'nan'"),
    ("train_pose_regressor.py", ["--epochs", "0"], "argument --epochs: expected an integer >= 1, got '0'"),
    ("train_pose_regressor.py", ["--epochs", "x"], "argument --epochs: expected an integer >= 1, got 'x'"),
    ("train_pose_regressor.py", ["--batch-size", "2.5"], "argument --batch-size: expected an integer >= 1"),
    ("train_pose_regressor.py", ["--seed", "4294967296"], "argument --seed: expected an integer seed in"),
    ("train_pose_regressor.py", ["--brightness", "inf"], "argument --brightness: expected a finite number in [0, 1]"),
    ("train_pose_regressor.py", ["--n-envs", "2"], "--n-envs: not a setting of recipe 'pose' (a pose run)"),
    ("train_pose_regressor.py", ["--flip", "False"], "unrecognized arguments: False"),  # --flip / --no-flip
])
def test_training_scripts_refuse_bad_numbers(script, args, message):
    assert_refused(run_script(script, *args), message, one_line=False)


def test_pose_script_refuses_a_bad_field_before_writing(tmp_path):
    result = run_script("train_pose_regressor.py", "--lr", "nan", "--out", str(tmp_path / "p.safetensors"))
    assert_refused(result, "train_pose_regressor.py: error: argument --lr: expected a finite number > 0, got 'nan'",
                   one_line=False)
    assert not list(tmp_path.iterdir())
