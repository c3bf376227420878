"""The procedural heads: determinism, the HPID export as the loader reads it, pose semantics, bad input and
interrupted exports. Real MuJoCo rendering throughout."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mjfrontal.data import HPIDError, load_hpid
from mjfrontal.data.grid import POSE_INDEX, POSES
from mjfrontal.data.synthetic import HAIR_STYLES, Studio, add_head, export_hpid, person_subject, series_variant, subject

PERSONS = 2


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    out = export_hpid(tmp_path_factory.mktemp("synth") / "hpid", persons=PERSONS, progress=False, workers=2)
    faces = load_hpid(out, cache_dir=tmp_path_factory.mktemp("cache"), progress=False)
    return out, faces


def _diff(a, b) -> float:
    return float(np.abs(a.astype(np.float32) - b.astype(np.float32)).mean())


# --- subjects ------------------------------------------------------------------------------------------

def test_subject_is_deterministic_and_subjects_differ():
    assert subject(7) == subject(7)
    assert subject(7) != subject(8)
    with Studio(subject(7)) as a, Studio(subject(7)) as b, Studio(subject(8)) as c:
        frame_a, box_a = a.render(15, -30)
        frame_b, box_b = b.render(15, -30)
        frame_c, _ = c.render(15, -30)
    np.testing.assert_array_equal(frame_a, frame_b)
    assert box_a == box_b
    assert _diff(frame_a, frame_c) > 2


def test_subjects_cover_the_styles():
    heads = [subject(k) for k in range(200)]
    assert {h.hair_style for h in heads} == set(HAIR_STYLES)
    assert any(h.glasses for h in heads) and not all(h.glasses for h in heads)
    assert len({h.beard for h in heads}) >= 4
    tones = [sum(h.skin) for h in heads]
    assert max(tones) - min(tones) > 1.2  # light to dark


def test_series_variant_is_close_to_the_subject():
    head = subject(3)
    assert series_variant(head, 1) == head
    second = series_variant(head, 2)
    assert second != head and second == series_variant(head, 2)
    changed = {f.name for f in dataclasses.fields(head) if getattr(head, f.name) != getattr(second, f.name)}
    assert changed and changed <= {"smile", "mouth_open", "brow_height", "eye_open", "hair_thickness",
                                   "key_light", "exposure"}


@pytest.mark.parametrize("bad", [-1, 1.5, "3", True])
def test_subject_rejects_bad_ids(bad):
    with pytest.raises(ValueError, match="subject k"):
        subject(bad)


def test_series_variant_rejects_bad_series():
    with pytest.raises(ValueError, match="series must be 1 or 2"):
        series_variant(subject(0), 3)


def test_add_head_works_on_any_spec_with_a_prefix():
    import mujoco

    spec = mujoco.MjSpec()
    for i, k in enumerate((1, 2)):
        body = spec.worldbody.add_body(name=f"person{i}", pos=[i, 0, 1.7])
        body.add_freejoint()
        face = add_head(body, spec, subject(k), prefix=f"p{i}_", neck=i == 0)
        assert face.points.shape[1] == 3 and face.points.shape == face.normals.shape
    model = spec.compile()
    assert 3 < model.body_mass[1] < 8 and 3 < model.body_mass[2] < 8  # kg, as a head
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(model.ngeom)]
    assert any(n.startswith("p0_") for n in names) and any(n.startswith("p1_") for n in names)
    assert "p0_neck" in names and "p1_neck" not in names
    assert model.nlight == 0 and model.ncam == 0
    assert (model.geom_contype == 0).all() and (model.geom_conaffinity == 0).all()


# --- the export --------------------------------------------------------------------------------------------

def test_export_is_the_hpid_layout(export):
    out, faces = export
    assert faces.crops.shape == (2 * PERSONS, 93, 64, 64, 3)
    assert sorted(p.name for p in out.iterdir()) == [f"Person{p:02d}" for p in range(1, PERSONS + 1)]
    assert (out / "Person01" / "person01146+0+0.jpg").is_file()
    assert (out / "Person02" / "person02200-90+0.jpg").is_file()
    txt = (out / "Person01" / "person01146+0+0.txt").read_text().splitlines()
    assert txt[:3] == ["person01146+0+0.jpg", "", "Face"] and len(txt) == 7


def test_boxes_frame_the_face_inside_the_image(export):
    out, _ = export
    sizes = {}
    for txt in out.glob("Person*/*.txt"):
        x, y, w, h = (int(v) for v in txt.read_text().splitlines()[3:7])
        assert 0 <= x - w // 2 and x + w // 2 <= 384 and 0 <= y - h // 2 and y + h // 2 <= 288, txt.name
        sizes[txt.stem[11:]] = (w, h)
    w, h = sizes["+0+0"]
    assert 90 <= w <= 140 and 90 <= h <= 140  # the HPID's frontal boxes are about 113 x 107
    assert sizes["+0-90"][0] < 0.85 * w  # a profile is narrower than a face


def test_crops_vary_with_pose(export):
    _, faces = export
    frontal = faces.crop(0, 0, 0)
    for tilt, pan in ((0, 45), (0, -90), (-60, 0), (60, 0), (-30, 30)):
        assert _diff(frontal, faces.crop(0, tilt, pan)) > 8, (tilt, pan)
    assert _diff(faces.crop(0, 0, 15), faces.crop(0, 0, 0)) < _diff(faces.crop(0, 0, 60), faces.crop(0, 0, 0))


def test_series_of_a_person_differ_less_than_persons(export):
    _, faces = export
    same = np.mean([_diff(faces.crops[0, i], faces.crops[1, i]) for i in range(len(POSES))])
    other = np.mean([_diff(faces.crops[0, i], faces.crops[2, i]) for i in range(len(POSES))])
    assert 0.5 < same < 0.6 * other, (same, other)


# --- pose semantics ---------------------------------------------------------------------------------------

def test_profiles_are_mirror_images_and_the_nose_points_as_in_the_hpid(export):
    _, faces = export
    for series in range(faces.n_series):
        left, right = faces.crop(series, 0, -90), faces.crop(series, 0, 90)
        assert _diff(left, right[:, ::-1]) < 0.6 * _diff(left, right), series
    with Studio(subject(person_subject(1))) as studio:
        nose = studio.face.points[np.argmax(studio.face.points[:, 0])]  # the most forward skin point
        # HPID: pan -90 shows the nose pointing to the image's right, pan +90 to the left
        assert studio.project(nose[None], 0, -90)[0, 0] > studio.width / 2 + 30
        assert studio.project(nose[None], 0, 90)[0, 0] < studio.width / 2 - 30


def test_tilt_minus_60_looks_down_on_the_hair():
    head = next(subject(k) for k in range(100) if subject(k).hair_style == "short")
    with Studio(head) as studio:
        hair, neck = studio.geom_ids("head_hair"), studio.geom_ids("head_neck")
        above, below = studio.segmentation(-60, 0), studio.segmentation(60, 0)
        assert np.isin(above, hair).sum() > 4 * np.isin(below, hair).sum()
        assert np.isin(below, neck).sum() > 4 * np.isin(above, neck).sum()
        # the extreme tilts: the face at the bottom of the frame from above, at the top from below
        _, (_, y_down, _, _) = studio.render(-90, 0)
        _, (_, y_up, _, _) = studio.render(90, 0)
        assert y_down > studio.height / 2 > y_up


# --- bad parameters and interrupted exports --------------------------------------------------------------

@pytest.mark.parametrize("persons", [0, -1, 100, 2.0, True])
def test_export_rejects_bad_persons(tmp_path, persons):
    with pytest.raises(ValueError, match="persons must be an int"):
        export_hpid(tmp_path / "out", persons=persons, progress=False)


def test_export_rejects_bad_out(tmp_path):
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("")
    with pytest.raises(ValueError, match="not empty"):
        export_hpid(full, persons=1, progress=False)
    afile = tmp_path / "afile"
    afile.write_text("")
    with pytest.raises(ValueError, match="is not a folder"):
        export_hpid(afile, persons=1, progress=False)
    with pytest.raises(ValueError, match="parent .* is not a folder"):
        export_hpid(afile / "out", persons=1, progress=False)
    with pytest.raises(ValueError, match="seed must be"):
        export_hpid(tmp_path / "out", persons=1, seed=-1, progress=False)


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs Linux /proc (unwritable even for root)")
def test_export_rejects_an_unwritable_parent():
    with pytest.raises(ValueError, match="out: cannot (create|write in) the parent folder"):
        export_hpid("/proc/mjfrontal-test/out", persons=1, progress=False)
    with pytest.raises(ValueError, match="out: cannot write in the parent folder"):
        export_hpid("/proc/mjfrontal-test-out", persons=1, progress=False)


@pytest.mark.parametrize("workers", [1, 2])
def test_interrupted_export_leaves_nothing(tmp_path, workers):
    out = tmp_path / "hpid"
    seen = []

    def stop(person, series):
        seen.append((person, series))
        raise KeyboardInterrupt  # as a user's Ctrl-C

    with pytest.raises(KeyboardInterrupt):
        export_hpid(out, persons=3, progress=False, workers=workers, callback=stop)
    assert len(seen) == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []
    with pytest.raises(HPIDError):
        load_hpid(out, cache_dir=tmp_path / "cache", progress=False)


def test_export_into_an_empty_folder(tmp_path, export):
    out, _ = export
    empty = tmp_path / "empty"
    empty.mkdir()
    # one person, rendered in this process; the same person as in the module's export, bit for bit
    assert export_hpid(empty, persons=1, progress=False, workers=1) == empty
    a = (empty / "Person01" / "person01146+0+0.jpg").read_bytes()
    assert a == (out / "Person01" / "person01146+0+0.jpg").read_bytes()
    assert [p.name for p in tmp_path.iterdir()] == ["empty"]
    assert POSE_INDEX[(0, 0)] == 46


def test_contact_sheet(tmp_path):
    import cv2

    from mjfrontal.data.synthetic import contact_sheet

    path = contact_sheet(tmp_path / "sheet.png", subjects=2, poses=((0, 0), (0, 90)), cell=64, blocks=1)
    sheet = cv2.imread(str(path))
    assert sheet.shape == (22 + 2 * 64, 64 * 4 // 3 + 2 * 64, 3)
    with pytest.raises(ValueError, match="subjects"):
        contact_sheet(tmp_path / "x.png", subjects=0)


def test_projection_matches_the_rendering():
    with Studio(subject(4)) as studio:
        model = studio.model
        import mujoco

        for tilt, pan in ((0, 0), (15, 30), (-30, -45)):
            seg = studio.segmentation(tilt, pan)
            for side in ("l", "r"):
                g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"head_iris_{side}")
                front = model.geom_pos[g] + [model.geom_size[g][0], 0, 0]  # the iris' front, in the head frame
                u, v = studio.project(front[None], tilt, pan)[0]
                assert seg[int(v), int(u)] in studio.geom_ids("head_iris") + studio.geom_ids("head_pupil"), \
                    (tilt, pan, side)
