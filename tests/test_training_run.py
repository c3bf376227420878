"""A smoke training run: its logs, Table III rows, TensorBoard events, checkpoints and best weights."""
import csv
import json

import pytest
from safetensors import safe_open

from mjfrontal.data.cache import META
from mjfrontal.evaluation import evaluate
from mjfrontal.training import get_preset, latest_checkpoint, list_checkpoints, load_qnet, train_dqn
from mjfrontal.training.checkpoint import FILES
from mjfrontal.training.logs import LOG_FIELDS, TABLE3_FIELDS

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def run(synthetic_faces, tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    config = get_preset("smoke", torch_threads=1)
    return out, config, train_dqn(config, synthetic_faces, out, progress=False)


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_run_summary(run):
    out, config, summary = run
    assert summary["steps"] == 400 and summary["episodes"] == 8
    assert summary["updates"] == 400 - config.learning_starts
    assert summary["epsilon"] == pytest.approx(config.epsilon(400))
    assert json.loads((out / "config.json").read_text())["total_steps"] == 400


def test_episode_log(run):
    out, config, _ = run
    rows = _rows(out / "log.csv")
    assert tuple(rows[0]) == LOG_FIELDS
    assert [int(r["step"]) for r in rows] == list(range(50, 401, 50))
    assert [int(r["episode"]) for r in rows] == list(range(1, 9))
    for r in rows:
        assert float(r["epsilon"]) == pytest.approx(config.epsilon(int(r["step"])), abs=1e-5)
        assert float(r["steps_per_s"]) > 0
    # updates start after step 100: the first two episodes have none, the later ones a loss and mean Q
    assert rows[0]["loss"] == "nan" and rows[0]["mean_q"] == "nan"
    assert all(float(r["loss"]) >= 0 and float(r["mean_q"]) == float(r["mean_q"]) for r in rows[2:])


def test_table3_and_tensorboard(run):
    out, _, summary = run
    rows = _rows(out / "table3.csv")
    assert tuple(rows[0]) == TABLE3_FIELDS
    assert [int(r["step"]) for r in rows] == [0, 200, 400]  # the untrained "Initial" row, then every 200
    assert len(summary["table3"]) == 3
    assert list((out / "tb").glob("events.out.tfevents.*"))
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tb"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"episode_reward", "epsilon", "mean_q", "loss", "steps_per_s", "train_reward", "test_pan"} <= tags
    assert [e.step for e in events.Scalars("train_reward")] == [0, 200, 400]


def test_checkpoints_and_weights(run):
    out, config, _ = run
    ckpts = list_checkpoints(out)
    assert [c.name for c in ckpts] == ["step_0000200", "step_0000400"]  # keep_checkpoints=2 of 0, 200, 400
    assert latest_checkpoint(out) == ckpts[-1]
    for c in ckpts:
        assert sorted(p.name for p in c.iterdir()) == sorted((*FILES, META))  # META: their checksums
    assert sorted(p.name for p in (out / "weights").iterdir()) == [
        "step_0000000.safetensors", "step_0000200.safetensors", "step_0000400.safetensors"]
    assert not list(out.rglob("*.pkl")) and not list(out.rglob("*.zip"))


def test_best_weights_load_and_evaluate(run, synthetic_faces):
    out, _, summary = run
    best = out / "best.safetensors"
    assert best.stat().st_size < 1_000_000
    with safe_open(str(best), "pt") as f:
        meta = f.metadata()
    assert meta["format"] == "mjfrontal-qnet-v1" and meta["input"] == "rgb01"
    rows = [r for r in _rows(out / "table3.csv") if int(r["step"]) > 0]
    chosen = max(rows, key=lambda r: float(r["train_reward"]))
    assert summary["best"]["step"] == int(chosen["step"]) == int(meta["step"])
    assert best.read_bytes() == (out / "weights" / f"step_{int(chosen['step']):07d}.safetensors").read_bytes()

    results = evaluate(load_qnet(best), episodes=10, faces=synthetic_faces, backend="lookup", progress=False)
    assert [r.split for r in results] == ["train", "test"]
    # the same weights, the same protocol: the training's own evaluation of that checkpoint
    assert results[0].mean_reward == pytest.approx(float(chosen["train_reward"]), abs=1e-4)
