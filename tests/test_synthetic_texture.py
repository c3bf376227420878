"""Procedural skin and hair textures: opt-in through Capture.texture, seeded per person, off by default."""
from dataclasses import replace

import numpy as np
import pytest

from mjfrontal.data.sim2real import SIM2REAL_CAPTURE, SIM2REAL_GEOMETRY
from mjfrontal.data.synthetic import Studio, subject
from mjfrontal.data.synthetic.capture import Capture
from mjfrontal.data.synthetic.parts import build
from mjfrontal.data.synthetic.texture import hair_texture, skin_texture, spherical_uv

TEXTURED = Capture(texture=1.0)


def test_textures_are_seeded_per_person():
    a, b = subject(1), subject(2)
    for make in (skin_texture, hair_texture):
        np.testing.assert_array_equal(make(a, 1.0), make(a, 1.0))  # same person, same pixels
        assert make(a, 1.0).dtype == np.uint8 and make(a, 1.0).shape == (256, 512, 3)
    # another person: other pixels, even where the flat colours are made equal
    same_colour = type(b)(**{**vars(b), "skin": a.skin, "hair_colour": a.hair_colour})
    for make in (skin_texture, hair_texture):
        assert np.abs(make(a, 1.0).astype(int) - make(same_colour, 1.0)).mean() > 3


def test_a_texture_modulates_its_part_colour():
    p = subject(3)
    for make, colour in ((skin_texture, p.skin), (hair_texture, p.hair_colour)):
        flat = np.round(255 * np.asarray(colour))
        assert (make(p, 0.0) == flat).all()  # strength 0: the flat colour
        image = make(p, 1.0).astype(float)
        assert (image.std(axis=(0, 1)) > 0.04 * flat).all()  # not flat: a few per cent of the colour
        np.testing.assert_allclose(image.mean(axis=(0, 1)), flat, atol=6)  # but the part's colour on average


def test_texture_coordinates_put_the_face_mid_map_and_no_face_across_the_seam():
    skull = next(m for m in build(subject(1)).meshes if m.name == "skull")
    uv, corners = spherical_uv(skull.vertices, skull.faces)
    assert corners.shape == skull.faces.shape and corners.max() < len(uv)
    face_u = uv[corners, 0]
    off_pole = np.abs(uv[corners, 1].mean(1) - 0.5) < 0.45  # (faces round a pole span every azimuth)
    assert (face_u.max(1) - face_u.min(1))[off_pole].max() < 0.1  # no face spans the map round the back
    front = skull.vertices[:, 0] > 0.08
    assert np.abs(uv[: len(skull.vertices)][front, 0] - 0.5).max() < 0.25
    # each corner's coordinate is its vertex's, moved by one whole map round at the seam
    shift = uv[corners] - uv[skull.faces]
    assert (np.isclose(shift[..., 0], 0, atol=1e-6) | np.isclose(shift[..., 0], 1, atol=1e-6)).all()
    assert (shift[..., 1] == 0).all()


def _face_crop(studio: Studio, tilt: float, pan: float) -> np.ndarray:
    frame, (x, y, w, h) = studio.render(tilt, pan)
    return frame[y - h // 2:y + h // 2, x - w // 2:x + w // 2].astype(float)


def test_texture_changes_the_crop_not_its_colour():
    head = subject(5)
    with Studio(head) as plain, Studio(head, capture=TEXTURED) as textured, \
            Studio(head, capture=TEXTURED) as again:
        for tilt, pan in ((0, 0), (-30, 45)):
            a, b = _face_crop(plain, tilt, pan), _face_crop(textured, tilt, pan)
            np.testing.assert_array_equal(b, _face_crop(again, tilt, pan))  # deterministic
            assert np.abs(a - b).mean() > 3  # the skin is no longer flat
            assert np.abs(a.mean(axis=(0, 1)) - b.mean(axis=(0, 1))).max() < 6  # its colour stays


def test_the_default_capture_is_untextured_and_keeps_its_cache_keys():
    assert Capture().texture == 0.0 and Capture().is_default
    # the keys every capture had before textures existed (existing cache folders stay valid)
    assert Capture().key() == "a88b798a5a"
    former = Capture(tilt_gain=0.6, box_shift=0.15, box_raise=0.09)  # the main job's before rule 24-4
    assert former.key() == "42268dcb07"
    assert Capture(tilt_gain=0.6, box_shift=0.15, box_raise=0.09, texture=1.0).key() != former.key()
    assert replace(former, random_studio=True, texture=1.0).key() == "2edf0c0085"  # sim2real-dqn-v2's
    from mjfrontal.training.recipes import RECIPES

    assert RECIPES["sim2real-detector"].sim2real_spec().capture.key() == "2edf0c0085"  # its run's renders
    assert SIM2REAL_GEOMETRY.key() == "c9b7fba10f"  # rule 24-4's
    assert SIM2REAL_CAPTURE.key() == "c3e345079c"  # the geometry, randomised studios and textures
    assert Capture(texture=1).key() == TEXTURED.key() and not TEXTURED.is_default
    with Studio(subject(5)) as plain:
        assert plain.model.ntex == 1  # the backdrop only
        assert plain.model.nmeshtexcoord == 0 and (plain.model.mat_texid == -1).all()
    with Studio(subject(5), capture=TEXTURED) as textured:
        assert textured.model.ntex == 3 and textured.model.nmeshtexcoord > 0


@pytest.mark.parametrize("value", [-0.1, 1.5, True, "1", None])
def test_bad_texture_strength_names_the_field(value):
    with pytest.raises(ValueError, match=r"Capture\.texture must be a number in \[0, 1\]"):
        Capture(texture=value)


def test_head_pitch_shoots_label_zero_from_below():
    from mjfrontal.data.synthetic import subject
    from mjfrontal.data.synthetic.studio import Studio
    from mjfrontal.training.recipes import RECIPES

    assert Capture(head_pitch=14).angles(0, 30) == (14.0, 30.0)
    assert Capture(tilt_gain=0.6, head_pitch=14).angles(-30, 0) == (-4.0, 0.0)
    assert Capture(tilt_curve=(9, 18, 36), head_pitch=5).angles(-15, 0) == (-4.0, 0.0)
    assert Capture(head_pitch=0.0).key() == Capture().key() and Capture(head_pitch=14).key() != Capture().key()
    assert RECIPES["sim2real-24-1"].sim2real_spec().capture.key() == "d5b53bdfb5"  # rule 24-1's renders
    for bad in (31, -40, True, "14"):
        with pytest.raises(ValueError, match="head_pitch"):
            Capture(head_pitch=bad)
    head = subject(3)
    with Studio(head, capture=Capture(head_pitch=14)) as pitched, Studio(head) as plain:
        frame, box = pitched.render(0, 0)  # the same camera as the plain studio's at label 14
        again, same_box = plain.render(14, 0)
    assert box == same_box and np.array_equal(frame, again)


def test_pitch_in_the_head_frame_equals_the_camera_pitch_facing_it_and_rolls_the_profile():
    from mjfrontal.data.synthetic import subject
    from mjfrontal.data.synthetic.studio import Studio

    world, head_frame = Capture(head_pitch=14), Capture(head_pitch=14, pitch_frame="head")
    assert head_frame.angles(0, 30) == (0.0, 30.0) and world.key() != head_frame.key()
    assert Capture(pitch_frame="head").key() == Capture().key()  # no pitch: nothing turns
    with pytest.raises(ValueError, match=r"Capture\.pitch_frame must be one of \('world', 'head'\), got 'neck'"):
        Capture(head_pitch=14, pitch_frame="neck")
    head = subject(3)
    with Studio(head, capture=world) as lowered, Studio(head, capture=head_frame) as turned, \
            Studio(head) as plain:
        for tilt in (-30, 0, 15):  # facing the camera: the same photograph
            a, box_a = lowered.render(tilt, 0)
            b, box_b = turned.render(tilt, 0)
            assert box_a == box_b and np.array_equal(a, b)
        # at profile the camera stays level (its position is the unpitched one) and its up vector rolls by 14 deg
        pos, rot = turned._camera(0, 90)
        level, level_rot = plain._camera(0, 90)
        np.testing.assert_allclose(pos, level, atol=1e-12)
        roll = np.degrees(np.arccos(np.clip(rot[:, 1] @ level_rot[:, 1], -1, 1)))
        assert abs(roll - 14) < 1e-9
        assert not np.array_equal(turned.render(0, 90)[0], lowered.render(0, 90)[0])


def test_pitch_per_pan_adds_to_the_head_pitch_between_the_grid_pans():
    from mjfrontal.data.grid import PANS
    from mjfrontal.data.synthetic import subject
    from mjfrontal.data.synthetic.studio import Studio
    from mjfrontal.training.recipes import RECIPES

    offsets = tuple(float(p) / 15 for p in PANS)  # -6 at pan -90 ... +6 at +90
    per_pan = Capture(head_pitch=10, pan_pitch=offsets)
    assert per_pan.angles(0, 30) == (12.0, 30.0) and per_pan.angles(0, -7.5) == (9.5, -7.5)
    assert per_pan.angles(0, 120) == (16.0, 120.0)  # beyond the grid: the last pan's pitch
    assert Capture(pan_pitch=()).key() == Capture().key() and per_pan.key() != Capture(head_pitch=10).key()
    assert RECIPES["sim2real-24-5"].sim2real_spec().capture.key() == "0a72f58eb0"
    for bad in ((1.0, 2.0), (50.0,) * len(PANS), (True,) * len(PANS), "flat"):
        with pytest.raises(ValueError, match=r"Capture\.pan_pitch must be \(\) or 13 pitches"):
            Capture(pan_pitch=bad)
    head = subject(3)
    with Studio(head, capture=per_pan) as pitched, Studio(head, capture=Capture(head_pitch=12)) as flat:
        frame, box = pitched.render(0, 30)  # at pan 30 the pitch is 10 + 2
        again, same_box = flat.render(0, 30)
    assert box == same_box and np.array_equal(frame, again)
