"""The HPID loader on the real database, and on small (broken) copies of an HPID-layout folder: one person of the
procedural heads' export, so that a fresh machine checks the loader too."""
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from mjfrontal.data import HPIDError, load_hpid
from mjfrontal.data.cache import write_entry
from mjfrontal.data.grid import POSE_INDEX


def test_real_hpid_shapes_and_splits(faces):
    assert faces.crops.shape == (30, 93, 64, 64, 3) and faces.crops.dtype == np.uint8
    assert faces.views.shape == (30, 93, 256, 256, 3)
    assert faces.grid.shape == (30, 7, 13, 64, 64, 3)
    assert faces.splits()["train"] == tuple(range(20)) and faces.splits()["test"] == tuple(range(20, 30))
    assert faces.crop(3, -90, 0).std() > 10  # the extreme tilts are exposed too


def test_crop_is_the_authors_crop(faces, hpid_path):
    # person 12, series 1 (series index 22), tilt -30, pan +45, cropped as preprocess_dataset.py does
    jpg = next((hpid_path / "Person12").glob("person121??-30+45.jpg"))
    lines = jpg.with_suffix(".txt").read_text().splitlines()
    x, y, w, h = (int(v) for v in lines[3:7])
    img = cv2.imread(str(jpg))
    w, h = int(w / 2), int(h / 2)
    patch = img[max(y - h, 0):min(y + h, img.shape[0]), max(x - w, 0):min(x + w, img.shape[1])]
    expected = cv2.resize(patch, (64, 64))[:, :, ::-1]  # RGB
    np.testing.assert_array_equal(faces.crop(22, -30, 45), expected)
    np.testing.assert_array_equal(faces.grid[22, 1, 9], expected)


def test_cache_is_reused_and_keyed_by_content(synthetic_hpid, tmp_path):
    small = _copy_person(synthetic_hpid, tmp_path / "hpid", 1)
    cache = tmp_path / "cache"
    first = load_hpid(small, cache_dir=cache, progress=False)
    entries = sorted(p.name for p in cache.iterdir())
    assert len(entries) == 1 and entries[0].startswith("hpid-")
    again = load_hpid(small, cache_dir=cache, progress=False)
    assert isinstance(again.crops, np.memmap) and Path(again.crops.filename).parent == cache / entries[0]
    np.testing.assert_array_equal(first.crops, again.crops)
    # a changed source file is a new key, never a stale hit
    txt = next((small / "Person01").glob("person011??+0+0.txt"))  # series 1 = series index 0
    lines = txt.read_text().splitlines()
    lines[3] = str(int(lines[3]) + 4)
    txt.write_text("\n".join(lines) + "\n")
    changed = load_hpid(small, cache_dir=cache, progress=False)
    assert len(list(cache.iterdir())) == 2
    assert not np.array_equal(changed.crop(0, 0, 0), first.crop(0, 0, 0))


def test_interrupted_cache_write_leaves_nothing(tmp_path):
    entry = tmp_path / "cache" / "hpid-abc"
    with pytest.raises(ValueError):  # an object array cannot be saved without pickle: the write dies midway
        write_entry(entry, {"crops": np.zeros(3, np.uint8), "views": np.array([object()])}, {})
    assert not entry.exists() and list((tmp_path / "cache").iterdir()) == []


def _copy_person(hpid: Path, dest: Path, person: int) -> Path:
    shutil.copytree(hpid / f"Person{person:02d}", dest / "Person01" if person == 1 else dest / f"Person{person:02d}")
    return dest


def _one(folder: Path, pattern: str) -> Path:
    return next(folder.glob(pattern))


def _break_missing_pose(root):
    _one(root / "Person01", "person011??+30+60.jpg").unlink()
    return "series 1 is missing 1 of its 93 poses"


def _break_extra_pose(root):
    src = _one(root / "Person01", "person011??+30+60.jpg")
    shutil.copy(src, src.with_name("person01193+45+60.jpg"))
    shutil.copy(src.with_suffix(".txt"), src.with_name("person01193+45+60.txt"))
    return "person01193+45+60.jpg: unexpected pose tilt=+45"


def _break_missing_txt(root):
    txt = _one(root / "Person01", "person012??-15+15.txt")
    txt.unlink()
    return f"{txt.name}: annotation file missing"


def _break_malformed_txt(root):
    txt = _one(root / "Person01", "person011??+0-45.txt")
    txt.write_text(txt.read_text().replace("Face", "Head"))
    return f"{txt.name}: malformed annotation"


def _break_non_integer_box(root):
    txt = _one(root / "Person01", "person011??+0-45.txt")
    lines = txt.read_text().splitlines()
    lines[5] = "wide"
    txt.write_text("\n".join(lines) + "\n")
    return f"{txt.name}: malformed annotation: lines 4-7 must be integers"


def _break_bad_jpeg(root):
    jpg = _one(root / "Person01", "person012??+60-90.jpg")
    jpg.write_bytes(b"not a jpeg at all" * 10)
    return f"{jpg.name}: not a decodable JPEG image"


def _break_box_outside(root):
    txt = _one(root / "Person01", "person011??-60+0.txt")
    lines = txt.read_text().splitlines()
    lines[3] = "900"
    txt.write_text("\n".join(lines) + "\n")
    return "face box centre (900"


def _break_bad_name(root):
    src = _one(root / "Person01", "person011??+0+0.jpg")
    shutil.copy(src, root / "Person01" / "person01_copy.jpg")
    return "person01_copy.jpg: unexpected file name"


def _break_gap(root):
    (root / "Person03").mkdir()
    return "missing folder(s) Person02"


@pytest.mark.parametrize("breaker", [_break_missing_pose, _break_extra_pose, _break_missing_txt, _break_malformed_txt,
                                     _break_non_integer_box, _break_bad_jpeg, _break_box_outside, _break_bad_name,
                                     _break_gap])
def test_broken_copy_gives_one_clear_error(synthetic_hpid, tmp_path, breaker):
    root = _copy_person(synthetic_hpid, tmp_path / "hpid", 1)
    expected = breaker(root)
    cache = tmp_path / "cache"
    with pytest.raises(HPIDError) as err:
        load_hpid(root, cache_dir=cache, progress=False)
    assert expected in str(err.value)
    assert not cache.exists() or not any(cache.glob("hpid-*/meta.json"))  # nothing half-written is left to read


def test_missing_folder_and_no_path(tmp_path, monkeypatch):
    with pytest.raises(HPIDError, match="HPID folder not found"):
        load_hpid(tmp_path / "nowhere")
    with pytest.raises(HPIDError, match="no PersonNN folders"):
        load_hpid(tmp_path)
    monkeypatch.delenv("MJFRONTAL_HPID", raising=False)
    with pytest.raises(HPIDError, match="MJFRONTAL_HPID"):
        load_hpid(None)


def test_env_var_gives_the_path(synthetic_hpid, tmp_path, monkeypatch):
    small = _copy_person(synthetic_hpid, tmp_path / "hpid", 1)
    monkeypatch.setenv("MJFRONTAL_HPID", str(small))
    faces = load_hpid(cache_dir=tmp_path / "cache", progress=False)
    assert faces.n_series == 2 and faces.source == str(small)
    assert POSE_INDEX[(0, 0)] == 46
