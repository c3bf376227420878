"""Arguments checked before any work: an output path that cannot be written (a folder, under a file, an
extension the writer does not make), --freeze without --init-from, and the sweep's settings before Ray is
imported; each refused in one line naming the flag and the value, exit code 2, nothing written. Every case
also names an agent file that does not exist: were the path checked after the work started, that would be
the error. Needs no ../shared."""
from __future__ import annotations

import pytest
from test_input_validation import assert_refused, run_cli

from mjfrontal.files import check_output, check_output_dir
from mjfrontal.training import get_preset, train_dqn
from mjfrontal.training.sweep import run_sweep

MISSING = "missing-agent.safetensors"


@pytest.fixture
def places(tmp_path):
    (tmp_path / "folder").mkdir()
    (tmp_path / "file.txt").write_text("a file")
    return tmp_path


@pytest.mark.parametrize("command, flag, value, message", [
    ("evaluate", "--json", "folder", "argument --json: {} is a folder; expected a file path"),
    ("evaluate", "--json", "file.txt/r.json", "argument --json: cannot write {}: {}/file.txt is a file, not a folder"),
    ("video", "--out", "x.avi", "argument --out: {} has extension '.avi'; supported: .mp4"),
    ("video", "--out", "x", "argument --out: {} has no extension; supported: .mp4"),
    ("video", "--out", "file.txt/x.mp4", "argument --out: cannot write {}: {}/file.txt is a file"),
    ("export-onnx", "--out", "folder", "argument --out: {} has no extension; supported: .onnx"),
    ("export-onnx", "--out", "q.txt", "argument --out: {} has extension '.txt'; supported: .onnx"),
    ("export-onnx", "--out", "file.txt/deeper/q.onnx", "argument --out: cannot write {}: {}/file.txt is a file"),
    ("track", "--out", "t.avi", "argument --out: {} has extension '.avi'; supported: .avif, .eps"),
    ("track", "--out", "file.txt/t.png", "argument --out: cannot write {}: {}/file.txt is a file"),
])
def test_an_output_that_cannot_be_written_is_refused_first(command, flag, value, message, places):
    target = places / value
    result = run_cli(command, "--agent", str(places / MISSING), flag, str(target))
    assert_refused(result, message.format(target, places))
    assert sorted(p.name for p in places.iterdir()) == ["file.txt", "folder"] and not any((places / "folder").iterdir())


def test_an_mp4_or_a_folder_to_make_is_taken(places):
    """The right extension and a folder still to make pass the check: the error is then the missing agent."""
    result = run_cli("video", "--agent", str(places / MISSING), "--out", str(places / "new" / "x.MP4"))
    assert result.returncode == 2 and "no weights file at" in result.stderr
    check_output(places / "new" / "deeper" / "r.json", "--json")
    assert check_output_dir(places / "folder", "--out") == places / "folder"


def test_train_refuses_freeze_without_init_from_and_an_out_that_is_a_file(places):
    out = places / "run"
    assert_refused(run_cli("train", "--dataset", "synthetic", "--preset", "smoke", "--freeze", "convolutions",
                           "--out", str(out)),
                   "freeze='convolutions' needs init_from (the network whose layers it keeps fixed)")
    assert not out.exists()
    assert_refused(run_cli("train", "--dataset", "synthetic", "--preset", "smoke", "--out", str(places / "file.txt")),
                   f"argument --out: {places / 'file.txt'} is a file; expected a folder")
    with pytest.raises(ValueError, match="freeze='trunk' needs init_from"):
        train_dqn(get_preset("smoke", freeze="trunk"), None, out, progress=False)
    assert not out.exists()


def test_the_sweep_checks_its_arguments_before_importing_ray(places):
    # Ray hidden: a check done after its import would name the missing extra instead
    assert_refused(run_cli("sweep", "--preset", "smoke", "--seeds", "1", "--freeze", "trunk",
                           "--out", str(places / "sweep"), hide=("ray",)),
                   "freeze='trunk' needs init_from")
    assert_refused(run_cli("sweep", "--preset", "smoke", "--seeds", "1", "--out", str(places / "file.txt"),
                           hide=("ray",)),
                   f"argument --out: {places / 'file.txt'} is a file; expected a folder")
    assert not (places / "sweep").exists()
    with pytest.raises(ValueError, match="freeze='convolutions' needs init_from"):
        run_sweep(["smoke"], [1], places / "sweep", overrides={"freeze": "convolutions"})
    assert not (places / "sweep").exists()
