"""Seeds x recipes through Ray Tune on a local Ray: the collected table equals the trials run on their own."""
import csv
import json

import pytest
import torch
from safetensors.torch import load_file

from mjfrontal.agents.network import TableINet
from mjfrontal.agents.pose import save_pose_net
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
    trial = [{k: v for k, v in r.items() if k not in ("recipe", "seed")} for r in result["rows"] if r["seed"] == 3]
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
    with pytest.raises(ValueError, match="unknown recipe 'fast'"):
        run_sweep(["fast"], [1], tmp_path)
    with pytest.raises(ValueError, match="at least one recipe and one seed"):
        run_sweep(["smoke"], [], tmp_path)
    with pytest.raises(ValueError, match="invalid DQN config: total_steps=0"):
        run_sweep(["smoke"], [1], tmp_path, overrides={"total_steps": 0})



def test_sweep_cli_trains_every_trial_from_the_trunk(synthetic_faces, cache_dir, tmp_path, monkeypatch):
    """`mjfrontal sweep --init-from REL --freeze convolutions`: each trial (run by Ray in a folder of its own)
    starts from that file, found by its absolute path, and keeps its convolutions."""
    from mjfrontal import cli
    from mjfrontal.agents.init_from import trunk_tensors

    torch.manual_seed(3)
    save_pose_net(TableINet(n_outputs=2), tmp_path / "pose.safetensors")
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "sweep"
    assert cli.main(["sweep", "--preset", "smoke", "--seed-list", "2", "--out", str(out), "--dataset", "synthetic",
                     "--cache-dir", str(cache_dir), "--total-steps", "200", "--eval-every", "200",
                     "--eval-episodes", "4", "--init-from", "pose.safetensors", "--freeze", "convolutions"]) == 0
    config = json.loads((out / "smoke-seed2" / "config.json").read_text())
    assert (config["init_from"], config["freeze"]) == (str(tmp_path / "pose.safetensors"), "convolutions")
    start, end = trunk_tensors(tmp_path / "pose.safetensors"), load_file(str(out / "smoke-seed2" / "best.safetensors"))
    assert all(torch.equal(end[k], start[k]) for k in start if k.startswith("features."))
    assert not torch.equal(end["head.0.weight"], start["head.0.weight"])


def test_sweep_cli_refuses_a_bad_freeze_by_name(tmp_path, capsys):
    from mjfrontal import cli

    with pytest.raises(SystemExit) as stop:  # argparse's choices
        cli.main(["sweep", "--recipe", "smoke", "--seed-list", "1", "--out", str(tmp_path / "s"),
                  "--freeze", "everything"])
    assert stop.value.code == 2
    assert "argument --freeze: invalid choice: 'everything'" in capsys.readouterr().err
