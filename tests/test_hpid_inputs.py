"""HPID inputs that used to be accepted but wrong: a truncated JPEG (decoded with its lower rows grey) and a
folder without the paper's 15 persons (a different test split, quietly). Small hostile copies of real files."""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from mjfrontal.data import FaceSet, HPIDError, load_hpid, split_series
from mjfrontal.data.hpid import read_jpeg
from mjfrontal.envs import FrontalShotEnv


def _copy(hpid: Path, dest: Path, persons: int) -> Path:
    """Persons 1..``persons`` of the real HPID, each folder a symlink (nothing of the HPID is copied)."""
    dest.mkdir()
    for p in range(1, persons + 1):
        (dest / f"Person{p:02d}").symlink_to(hpid / f"Person{p:02d}", target_is_directory=True)
    return dest


def _one_person_with(hpid: Path, dest: Path, damage) -> Path:
    """Person 1 of the real HPID (its files symlinked), with one JPEG replaced by ``damage(bytes)``."""
    folder = dest / "Person01"
    folder.mkdir(parents=True)
    for f in (hpid / "Person01").iterdir():
        (folder / f.name).symlink_to(f)
    jpg = folder / "person01146+0+0.jpg"
    data = jpg.read_bytes()
    jpg.unlink()
    jpg.write_bytes(damage(data))
    return jpg


def test_a_truncated_jpeg_is_refused_naming_the_file(hpid_path, tmp_path):
    jpg = _one_person_with(hpid_path, tmp_path / "hpid", lambda data: data[:2000])
    assert cv2.imread(str(jpg)) is not None, "OpenCV alone decodes the cut file (its lower rows grey)"
    with pytest.raises(HPIDError, match=re.escape(f"{jpg}: truncated JPEG (2000 bytes")):
        load_hpid(tmp_path / "hpid", cache_dir=tmp_path / "cache", progress=False)
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir()), "nothing cached"


def test_a_file_that_is_not_a_jpeg_is_refused(hpid_path, tmp_path):
    jpg = _one_person_with(hpid_path, tmp_path / "hpid", lambda data: b"GIF89a" + data[6:])
    with pytest.raises(HPIDError, match=re.escape(f"{jpg}: not a decodable JPEG image (it does not start")):
        load_hpid(tmp_path / "hpid", cache_dir=tmp_path / "cache", progress=False)


def test_padding_after_the_end_marker_is_accepted(hpid_path, tmp_path):
    _one_person_with(hpid_path, tmp_path / "hpid", lambda data: data + b"\0" * 16)
    faces = load_hpid(tmp_path / "hpid", cache_dir=tmp_path / "cache", progress=False)
    assert faces.n_series == 2


SOURCES = ["synthetic_hpid", "hpid_path"]  # the procedural heads' export (a fresh clone has it) and the real HPID


def _cut_with_end_marker(data: bytes) -> bytes:
    return data[:len(data) // 2] + b"\xff\xd9"  # ends in FF D9 as a sound file does


@pytest.mark.parametrize("source", SOURCES)
@pytest.mark.parametrize("damage, message", [
    (_cut_with_end_marker, "corrupt JPEG data (libjpeg: Corrupt JPEG data: premature end of data segment)"),
    (lambda data: data[:3000] + b"\0" * 500 + data[3500:], "corrupt JPEG data (libjpeg: Corrupt JPEG data"),
    (lambda data: data + b"trailing", "8 byte(s) after the end-of-image marker FF D9 (the image itself is complete)"),
    (lambda data: data[:2000], "truncated JPEG (2000 bytes, no end-of-image marker FF D9 at the end"),
], ids=["cut-then-FFD9", "zeroed-run", "trailing-bytes", "cut"])
def test_a_damaged_jpeg_is_refused_with_its_own_wording(source, damage, message, request, tmp_path):
    jpg = _one_person_with(request.getfixturevalue(source), tmp_path / "hpid", damage)
    with pytest.raises(HPIDError, match=re.escape(f"{jpg}: {message}")):
        load_hpid(tmp_path / "hpid", cache_dir=tmp_path / "cache", progress=False)
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir()), "nothing cached"


@pytest.mark.parametrize("source", SOURCES)
def test_the_corrupt_file_is_one_opencv_alone_takes(source, request, tmp_path):
    """The premise: OpenCV decodes the file cut and closed with FF D9, its lower rows grey (libjpeg's warning
    printed, not raised)."""
    jpg = _one_person_with(request.getfixturevalue(source), tmp_path / "hpid", _cut_with_end_marker)
    image = cv2.imread(str(jpg))
    assert image is not None and image.shape == (288, 384, 3)


@pytest.mark.parametrize("source", SOURCES)
def test_sound_files_decode_to_opencvs_pixels(source, request):
    """The strict check decides only whether a file is read: the pixels stay OpenCV's, bit for bit (the shipped
    numbers rest on them)."""
    files = sorted(request.getfixturevalue(source).glob("Person*/*.jpg"))
    assert len(files) == 15 * 2 * 93
    for path in files[::97]:
        assert np.array_equal(read_jpeg(path), cv2.imread(str(path), cv2.IMREAD_COLOR)), path


def test_every_real_hpid_file_passes(faces):
    assert faces.n_series == 30 and faces.n_persons == 15


def test_split_needs_the_papers_persons_or_an_explicit_split():
    assert split_series(15)["test"] == tuple(range(20, 30))
    with pytest.raises(ValueError, match=r"holds 14 persons, not the paper's 15 .*--train-persons N, N in 1\.\.13"):
        split_series(14)
    assert split_series(14, train_persons=9) == {"train": tuple(range(18)), "test": tuple(range(18, 28))}
    assert split_series(3, train_persons=np.int64(2))["test"] == (4, 5)
    for bad in (True, 2.0, 14):
        with pytest.raises(ValueError, match="train_persons must be an int in"):
            split_series(14, train_persons=bad)


def test_fourteen_persons_make_no_quiet_test_split(faces):
    fourteen = FaceSet(crops=faces.crops[:28], views=faces.views[:28], source="14 persons of the HPID")
    with pytest.raises(ValueError, match="14 persons of the HPID holds 14 persons"):
        FrontalShotEnv(faces=fourteen, split="test", backend="lookup")
    env = FrontalShotEnv(faces=fourteen, split="test", backend="lookup", train_persons=9)
    assert env.series_pool == tuple(range(18, 28))
    env.close()
    assert FrontalShotEnv(faces=fourteen, split="all", backend="lookup").series_pool == tuple(range(28))
    odd = FaceSet(crops=faces.crops[:29], views=faces.views[:29], source="29 series")
    with pytest.raises(ValueError, match="29 series holds 29 series, not 2 per person"):
        odd.splits(train_persons=10)


def _evaluate(*args, cache: Path, out: Path) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "mjfrontal.cli", "evaluate", "--agent", "oracle", "--backend", "lookup",
           "--episodes", "2", "--steps", "2", "--cache-dir", str(cache), "--json", str(out), *args]
    return subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "MJFRONTAL_HPID": ""},
                          check=False)


def test_evaluate_refuses_a_smaller_hpid_unless_the_split_is_given(hpid_path, tmp_path):
    small = _copy(hpid_path, tmp_path / "hpid", 3)
    out = tmp_path / "r.json"
    refused = _evaluate("--hpid", str(small), cache=tmp_path / "cache", out=out)
    assert refused.returncode == 2 and "holds 3 persons, not the paper's 15" in refused.stderr
    assert not out.exists()
    given = _evaluate("--hpid", str(small), "--train-persons", "2", cache=tmp_path / "cache", out=out)
    assert given.returncode == 0, given.stderr[-2000:]
    dataset = json.loads(out.read_text())["dataset"]
    assert dataset == {"source": str(small), "persons": 3, "series": 6, "series_per_person": 2, "train_persons": 2,
                       "train_persons_given": True, "splits": {"train": [0, 1, 2, 3], "test": [4, 5]}}


def test_evaluate_reports_the_papers_split(hpid_path, faces, cache_dir, tmp_path):
    result = _evaluate("--hpid", str(hpid_path), "--split", "test", "all", cache=cache_dir, out=tmp_path / "r.json")
    assert result.returncode == 0, result.stderr[-2000:]
    dataset = json.loads((tmp_path / "r.json").read_text())["dataset"]
    assert (dataset["persons"], dataset["series"], dataset["train_persons"], dataset["train_persons_given"]) == \
        (15, 30, 10, False)
    assert dataset["splits"] == {"test": list(range(20, 30)), "all": list(range(30))}
