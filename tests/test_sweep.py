"""Seeds x presets through Ray Tune on a local Ray: the collected table equals the trials run on their own."""
import csv

import pytest
import torch
from safetensors.torch import load_file

from mjfrontal.agents.weights import read_metadata

from mjfrontal.training import get_preset, train_dqn
from mjfrontal.training.sweep import SWEEP_FIELDS, collect, run_sweep

pytest.importorskip("ray.tune", reason="the sweep extra (pip install 'mjfrontal[sweep]') is not installed")
pytestmark = pytest.mark.usefixtures("one_thread")

OVERRIDES = {"total_steps": 200, "eval_every": 100, "eval_episodes": 4}


@pytest.fixture(scope="module")
def sweep(synthetic_faces, cache_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")  # the trials read the procedural heads synthetic_faces put in cache_dir
    return out, run_sweep(["smoke"], [0, 3], out, dataset="synthetic", cache_dir=str(cache_dir), overrides=OVERRIDES)


def test_sweep_table_holds_every_trial(sweep):
    out, result = sweep
    with open(out / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == SWEEP_FIELDS
    assert [(r["seed"], r["step"]) for r in rows] == [(s, t) for s in ("0", "3") for t in ("0", "100", "200")]
    summary = (out / "summary.md").read_text()
    assert "| smoke | step 200 |" in summary and "| smoke | best on train |" in summary and "±" in summary
    assert result["summary"].strip() == summary.strip()


def test_a_trial_is_the_same_run_as_train_dqn(sweep, synthetic_faces, tmp_path):
    out, result = sweep
    direct = train_dqn(get_preset("smoke", seed=3, **OVERRIDES), synthetic_faces, tmp_path / "direct", progress=False)
    trial = [{k: v for k, v in r.items() if k not in ("preset", "seed")} for r in result["rows"] if r["seed"] == 3]
    assert trial == direct["table3"]
    # safetensors orders its metadata as it likes: compare what the files hold
    a, b = out / "smoke-seed3" / "best.safetensors", tmp_path / "direct" / "best.safetensors"
    assert read_metadata(a) == read_metadata(b)
    ta, tb = load_file(str(a)), load_file(str(b))
    assert ta.keys() == tb.keys() and all(torch.equal(ta[k], tb[k]) for k in ta)


def test_finished_trials_are_read_back_not_retrained(sweep, cache_dir):
    out, result = sweep
    weights = sorted(out.glob("smoke-seed*/weights/*.safetensors"))
    stamps = [p.stat().st_mtime_ns for p in weights]
    again = run_sweep(["smoke"], [0, 3], out, dataset="synthetic", cache_dir=str(cache_dir), overrides=OVERRIDES)
    assert again["rows"] == result["rows"] == collect(out, ["smoke"], [0, 3])["rows"]
    assert [p.stat().st_mtime_ns for p in weights] == stamps


def test_bad_sweeps_fail_before_ray_starts(tmp_path):
    with pytest.raises(ValueError, match="unknown preset 'fast'"):
        run_sweep(["fast"], [1], tmp_path)
    with pytest.raises(ValueError, match="at least one preset and one seed"):
        run_sweep(["smoke"], [], tmp_path)
    with pytest.raises(ValueError, match="invalid DQN config: total_steps=0"):
        run_sweep(["smoke"], [1], tmp_path, overrides={"total_steps": 0})
