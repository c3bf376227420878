"""The HPID cropped at the face detector's boxes (load_hpid(crop='detector'), mjfrontal.data.detected), its
cache, its fallback, and `mjfrontal evaluate --crop detector`. Small tests on a two-person copy of the real
HPID; the rows we report, on all of it."""
import json
import subprocess
import sys
import warnings

import cv2
import numpy as np
import pytest

from mjfrontal.data.crops import FALLBACKS
from mjfrontal.data.detected import RULES, hpid_detections, nearest_found
from mjfrontal.data.detector import Detection, crop_box
from mjfrontal.data.grid import POSE_INDEX, POSES
from mjfrontal.data.hpid import load_hpid, read_jpeg, scan


@pytest.fixture(scope="module")
def two_persons(hpid_path, tmp_path_factory):
    """Person01 and Person02 of the real HPID (symlinked): 4 series, 372 frames."""
    root = tmp_path_factory.mktemp("hpid2")
    for p in ("Person01", "Person02"):
        (root / p).symlink_to(hpid_path / p, target_is_directory=True)
    return root


@pytest.fixture(scope="module")
def small_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("detcache")


def test_nearest_found_takes_the_nearest_pose_with_a_face():
    found = np.zeros(len(POSES), bool)
    assert (nearest_found(found) == -1).all()
    found[POSE_INDEX[(0, 0)]] = found[POSE_INDEX[(0, 45)]] = True
    near = nearest_found(found)
    assert near[POSE_INDEX[(0, 0)]] == POSE_INDEX[(0, 0)] and near[POSE_INDEX[(0, 45)]] == POSE_INDEX[(0, 45)]
    assert near[POSE_INDEX[(0, 15)]] == POSE_INDEX[(0, 0)] and near[POSE_INDEX[(15, 60)]] == POSE_INDEX[(0, 45)]
    assert near[POSE_INDEX[(0, 30)]] == POSE_INDEX[(0, 45)]  # 15 deg from it, 30 from frontal
    # frontal between two found poses 15 deg away: the one listed first in POSES
    found2 = np.zeros(len(POSES), bool)
    found2[POSE_INDEX[(0, -15)]] = found2[POSE_INDEX[(0, 15)]] = True
    assert nearest_found(found2)[POSE_INDEX[(0, 0)]] == min(POSE_INDEX[(0, -15)], POSE_INDEX[(0, 15)])


def test_detector_crops_and_their_fallbacks(two_persons, small_cache):
    det = hpid_detections(two_persons, small_cache, progress=False)
    files = scan(two_persons)
    assert det.boxes.shape == (4, 93, 4) and det.found[:, POSE_INDEX[(0, 0)]].all()
    assert 0 < det.found.sum() < det.found.size  # profiles are missed
    keep, blank = det.crops("keep"), det.crops("blank")
    for s in range(4):
        missed = np.flatnonzero(~det.found[s])
        for i in (POSE_INDEX[(0, 0)], missed[0]):
            rgb = cv2.cvtColor(read_jpeg(files[s][i]), cv2.COLOR_BGR2RGB)
            k = det.source_pose[s, i]  # the frame's own box, or the nearest pose's where it has none
            assert (k == i) == bool(det.found[s, i])
            np.testing.assert_array_equal(keep[s, i], crop_box(rgb, Detection(*det.boxes[s, k], det.scores[s, k])))
        assert not blank[s, missed].any() and (blank[s, det.found[s]] == keep[s, det.found[s]]).all()
    assert det.summary(range(4), "keep") == {"frames": 372, "detected": int(det.found.sum()),
                                             "kept": int((~det.found).sum()), "blank": 0}
    assert det.summary(range(4), "blank")["blank"] == int((~det.found).sum())
    assert set(RULES) == set(FALLBACKS)


def test_the_faceset_and_its_cache(two_persons, small_cache):
    annotated = load_hpid(two_persons, small_cache, progress=False)
    for fallback in FALLBACKS:
        faces = load_hpid(two_persons, small_cache, progress=False, crop="detector", fallback=fallback)
        np.testing.assert_array_equal(faces.crops, hpid_detections(two_persons, small_cache).crops(fallback))
        np.testing.assert_array_equal(faces.views, annotated.views)
        assert f"fallback {fallback}" in faces.source
    # a damaged entry is refused by its check and built again, to the same arrays
    entry = next(small_cache.glob("hpid-detected-*"))
    before = hpid_detections(two_persons, small_cache).keep_crops.copy()
    with open(entry / "keep_crops.npy", "r+b") as f:
        f.seek(-5, 2)
        f.write(b"\xff\x00\xff\x00\xff")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        again = hpid_detections(two_persons, small_cache, progress=False)
    assert any("rebuilding a damaged cache entry" in str(w.message) for w in caught)
    np.testing.assert_array_equal(again.keep_crops, before)


def test_bad_crop_or_fallback_names_are_refused(two_persons):
    with pytest.raises(ValueError, match="crop must be one of .*'annotated', 'detector'.*got 'box'"):
        load_hpid(two_persons, crop="box")
    with pytest.raises(ValueError, match="fallback must be one of .*'keep', 'blank'.*got 'last'"):
        load_hpid(two_persons, crop="detector", fallback="last")


def test_cli_evaluate_crop_detector_reports_the_fallback(two_persons, small_cache, tmp_path):
    out = tmp_path / "r.json"
    run = subprocess.run([sys.executable, "-m", "mjfrontal.cli", "evaluate", "--agent", "oracle", "--backend", "lookup",
                          "--hpid", str(two_persons), "--cache-dir", str(small_cache), "--train-persons", "1",
                          "--episodes", "5", "--crop", "detector", "--fallback", "blank", "--json", str(out)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    protocol = json.loads(out.read_text())["protocol"]
    assert protocol["crop"] == "detector" and protocol["fallback"] == "blank" and protocol["rule"] == RULES["blank"]
    det = hpid_detections(two_persons, small_cache)
    assert protocol["frames"]["train"] == det.summary([0, 1], "blank")
    assert protocol["frames"]["test"] == det.summary([2, 3], "blank")
    assert "dlib HOG" in protocol["detector"]


def test_procedural_frames_cropped_by_the_detector(small_cache):
    """The sim-to-real set's detector crops: the detector on the studio's rendered frames, as on the HPID's."""
    from mjfrontal.data.synthetic.capture import Capture
    from mjfrontal.data.synthetic.dataset import load_synthetic

    capture = Capture(tilt_gain=0.6)  # calibrated: no live heads, as the sim-to-real set's exports
    boxed = load_synthetic(persons=2, seed=5, cache_dir=small_cache, progress=False, capture=capture)
    detected = load_synthetic(persons=2, seed=5, cache_dir=small_cache, progress=False, capture=capture,
                              crop="detector")
    folder = next(small_cache.glob("synthetic-v*-p2-s5-c*"))
    assert np.array_equal(detected.crops, load_hpid(folder, small_cache, progress=False, crop="detector").crops)
    assert detected.crops.shape == boxed.crops.shape and not np.array_equal(detected.crops, boxed.crops)
    assert detected.heads is None and "detector crops" in detected.source
    frontal = POSE_INDEX[(0, 0)]
    assert detected.crops[:, frontal].std() > 20  # a face found and cropped at the frontal pose of each series
