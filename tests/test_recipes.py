"""Recipes are data, and :func:`train` is the one way to run one: Python, the command line and a run folder's
record give the same run, bit for bit."""
import json
import os
import subprocess
import sys

import pytest
import torch
from safetensors.torch import load_file

from mjfrontal.training import RECIPES, get_recipe, train
from mjfrontal.training.cli import build_parser, overrides_of, recipe_name
from mjfrontal.training.recipes import Recipe, recorded_recipe

pytestmark = pytest.mark.usefixtures("one_thread")
SHORT = {"total_steps": 200, "eval_every": 100, "eval_episodes": 2}


def _tensors(path):
    return load_file(str(path))


def _same_weights(a, b):
    ta, tb = _tensors(a), _tensors(b)
    return ta.keys() == tb.keys() and all(torch.equal(ta[k], tb[k]) for k in ta)


@pytest.mark.parametrize("name", sorted(RECIPES))
def test_every_recipe_makes_its_config(name):
    recipe = get_recipe(name)
    config = recipe.make_config(seed=7)
    assert config.seed == 7
    assert recipe.stages[-1] == recipe.algorithm and (recipe.trunk is None) == (len(recipe.stages) == 1)
    if recipe.algorithm == "dqn":
        assert config.select_on == "train" or recipe.dataset != "hpid"  # the real test persons never select
    assert Recipe(**json.loads(json.dumps(recipe.to_dict()))) == recipe  # what recipe.json holds reads back


def test_bad_recipes_are_refused_by_name():
    with pytest.raises(ValueError, match="unknown recipe 'fast'"):
        get_recipe("fast")
    with pytest.raises(ValueError, match="invalid recipe 'x': dataset='faces'"):
        Recipe("x", "", dataset="faces")
    with pytest.raises(ValueError, match="crop='detector' with dataset='synthetic'"):
        Recipe("x", "", dataset="synthetic", crop="detector")
    with pytest.raises(ValueError, match="capture with dataset='hpid'"):
        Recipe("x", "", dataset="hpid", capture={"head_pitch": 14})
    with pytest.raises(ValueError, match=r"invalid recipe 'x': capture \['pitch'\]"):
        Recipe("x", "", capture={"pitch": 14})
    with pytest.raises(ValueError, match="Capture.pitch_frame must be one of"):
        Recipe("x", "", capture={"head_pitch": 14, "pitch_frame": "neck"})


def test_a_recipe_names_how_its_sim_to_real_set_is_photographed_and_cropped():
    from mjfrontal.data.sim2real import SIM2REAL_CAPTURE

    assert get_recipe("sim2real").sim2real_spec().capture == SIM2REAL_CAPTURE
    turned = get_recipe("sim2real-24-2").sim2real_spec()
    assert (turned.capture.head_pitch, turned.capture.pitch_frame, turned.capture.texture) == (14.0, "head", 1.0)
    assert get_recipe("sim2real-detector").sim2real_spec().crop == "detector"
    with pytest.raises(ValueError, match="--n-envs: not a setting of recipe 'smoke'"):
        overrides_of(build_parser().parse_args(["--recipe", "smoke", "--n-envs", "2"]))


def test_python_and_the_command_line_give_the_same_run(tmp_path, cache_dir):
    direct = train("smoke", out=tmp_path / "py", cache_dir=cache_dir, progress=False, **SHORT)
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in SHORT.items()]
    done = subprocess.run([sys.executable, "-m", "mjfrontal.cli", "train", "--recipe", "smoke", "--out",
                           str(tmp_path / "cli"), "--cache-dir", str(cache_dir), "--no-progress", *flags],
                          capture_output=True, text=True, env={**os.environ, "MUJOCO_GL": "egl"})
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "cli" / "table3.csv").read_text() == (tmp_path / "py" / "table3.csv").read_text()
    assert _same_weights(tmp_path / "cli" / "best.safetensors", direct["best"]["path"])
    record = recorded_recipe(tmp_path / "cli")
    assert record["recipe"] == get_recipe("smoke") and record["overrides"] == SHORT


def test_resume_reads_the_recipe_from_the_run_folder(tmp_path, cache_dir):
    out = tmp_path / "run"
    train("smoke", out=out, cache_dir=cache_dir, progress=False, **SHORT)
    args = build_parser().parse_args(["--resume", "--out", str(out), "--total-steps", "300"])
    assert recipe_name(args) == "smoke"  # not the command's default, sim2real
    summary = train(None, out=out, resume=True, cache_dir=cache_dir, progress=False, total_steps=300)
    assert summary["steps"] == 300 and summary["config"]["preset"] == "smoke"
