"""Sim-to-real tools: the studio's capture (label-to-rotation gains, face box, randomised sessions) and the
image-space randomisation of a FaceSet, each deterministic per seed."""
import numpy as np
import pytest

from mjfrontal.data.kornia_sessions import kornia_crops, kornia_sessions
from mjfrontal.data.synthetic import Studio, series_variant, subject
from mjfrontal.data.synthetic.capture import Capture

HEAD = series_variant(subject(7), 1)


def test_default_capture_is_the_geometric_studio():
    with Studio(HEAD) as plain, Studio(HEAD, capture=Capture()) as explicit:
        for pose in [(0, 0), (30, -45), (-60, 90)]:
            a, box_a = plain.render(*pose)
            b, box_b = explicit.render(*pose)
            assert np.array_equal(a, b) and box_a == box_b


def test_gains_map_a_label_to_a_smaller_rotation():
    """A label at gain g is photographed as the geometric pose g * label."""
    cap = Capture(tilt_gain=0.5, pan_gain=0.8)
    with Studio(HEAD, capture=cap) as calibrated, Studio(HEAD) as geometric:
        for tilt, pan in [(60, 0), (-30, 45), (15, -90)]:
            a, box_a = calibrated.render(tilt, pan)
            b, box_b = geometric.render(0.5 * tilt, 0.8 * pan)
            assert np.array_equal(a, b) and box_a == box_b


def test_a_tilt_curve_photographs_each_label_at_its_own_tilt():
    """The curve gives the head's tilt at labels 15, 30 and 60 (mirrored below 0, linear between); it leaves
    the key of every capture without one as it was, and a curve that does not rise is refused by name."""
    cap = Capture(tilt_curve=(7, 11.6, 16), box_shift=0.15)
    assert cap.angles(-60, 45) == (-16.0, 45.0) and cap.angles(22.5, 0)[0] == pytest.approx(9.3)
    assert cap.angles(90, 0)[0] == pytest.approx(20.4)  # the last segment goes on
    with Studio(HEAD, capture=cap) as curved, Studio(HEAD, capture=Capture(box_shift=0.15)) as geometric:
        a, box_a = curved.render(30, -45)
        b, box_b = geometric.render(11.6, -45)
        assert np.array_equal(a, b) and box_a == box_b
    assert Capture(tilt_gain=0.6, box_shift=0.15, box_raise=0.09).key() == "42268dcb07"  # the former main job's
    assert cap.key() != Capture(box_shift=0.15).key()
    for bad in [(7, 11.6), (11.6, 7, 16), (7, 11.6, 100), ("7", 11.6, 16)]:
        with pytest.raises(ValueError, match=r"Capture\.tilt_curve must be"):
            Capture(tilt_curve=bad)


def test_box_scale_scales_the_face_box_about_its_centre():
    with Studio(HEAD) as plain, Studio(HEAD, capture=Capture(box_scale=0.8)) as tight:
        for pose in [(0, 0), (30, 45), (-30, -90)]:
            x, y, w, h = plain.face_box(*pose)
            xs, ys, ws, hs = tight.face_box(*pose)
            assert (xs, ys) == (x, y)
            assert abs(ws - 0.8 * w) <= 1.0 and abs(hs - 0.8 * h) <= 1.0


def test_randomised_sessions_repeat_per_seed_and_differ_across_seeds():
    cap = Capture(random_studio=True)
    with Studio(HEAD, capture=cap, session_seed=[0, 1, 1]) as a, \
            Studio(HEAD, capture=cap, session_seed=[0, 1, 1]) as b, \
            Studio(HEAD, capture=cap, session_seed=[0, 1, 2]) as c, Studio(HEAD) as plain:
        fa, box = a.render(15, 30)
        fb, _ = b.render(15, 30)
        fc, _ = c.render(15, 30)
        fp, box_p = plain.render(15, 30)
    assert np.array_equal(fa, fb)
    assert np.abs(fa.astype(int) - fc).mean() > 2.0  # another session: other lamps and wall
    assert np.abs(fa.astype(int) - fp).mean() > 2.0
    assert box == box_p  # the randomised session moves no geometry


def test_a_randomised_capture_needs_a_session_seed():
    with pytest.raises(ValueError, match="session_seed"):
        Studio(HEAD, capture=Capture(random_studio=True))
    with pytest.raises(ValueError, match="tilt_gain"):
        Capture(tilt_gain=0.0)


def test_image_randomisation_is_deterministic_per_seed(synthetic_faces):
    crops = np.asarray(synthetic_faces.crops[:2, :20])
    a, b, c = kornia_crops(crops, seed=3), kornia_crops(crops, seed=3), kornia_crops(crops, seed=4)
    assert a.shape == crops.shape and a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.abs(a.astype(int) - crops).mean() > 3.0


def test_kornia_sessions_orders_copies_after_the_originals(synthetic_faces):
    faces = kornia_sessions(synthetic_faces, (0, 5), sessions=2, seed=1, progress=False)
    assert faces.n_series == 6
    assert np.array_equal(faces.crops[0], synthetic_faces.crops[0])
    assert np.array_equal(faces.crops[1], synthetic_faces.crops[5])
    again = kornia_sessions(synthetic_faces, (0, 5), sessions=2, seed=1, progress=False)
    assert np.array_equal(faces.crops, again.crops)
    with pytest.raises(ValueError, match="sessions"):
        kornia_sessions(synthetic_faces, (0,), sessions=0)


def test_box_shift_moves_the_box_centre_with_the_pan():
    """box_shift s moves the centre by -s * sin(pan) * (width of the face points), keeping the box's size."""
    with Studio(HEAD) as plain, Studio(HEAD, capture=Capture(box_shift=0.15)) as shifted:
        for tilt, pan in [(0, 0), (30, 45), (-30, -90), (0, 90)]:
            x, y, w, h = plain.face_box(tilt, pan)
            xs, ys, ws, hs = shifted.face_box(tilt, pan)
            assert (ys, ws, hs) == (y, w, h)
            assert abs((xs - x) + 0.15 * np.sin(np.radians(pan)) * w) <= 1.0
            assert (xs == x) == (pan == 0)
    with pytest.raises(ValueError, match="box_shift"):
        Capture(box_shift=0.9)


def test_box_raise_moves_the_box_up_by_a_share_of_its_height():
    with Studio(HEAD) as plain, Studio(HEAD, capture=Capture(box_raise=0.09)) as raised:
        for pose in [(0, 0), (30, 45), (-60, -90)]:
            x, y, w, h = plain.face_box(*pose)
            xr, yr, wr, hr = raised.face_box(*pose)
            assert (xr, wr, hr) == (x, w, h)
            assert abs((y - yr) - 0.09 * h) <= 1.0 and yr < y


def test_sim2real_set_holds_out_persons_with_their_own_randomised_copies(synthetic_faces, cache_dir):
    from mjfrontal.data.sim2real import Sim2RealSpec, sim2real_faces

    recipe = Sim2RealSpec(seeds=(0,), capture=Capture(), sessions=1, held_out=2, held_out_sessions=1)
    faces = sim2real_faces(recipe, cache_dir=cache_dir, workers=1, progress=False)
    split = faces.splits()
    assert len(split["train"]) == 2 * 26 and split["test"] == tuple(range(52, 60))
    assert np.array_equal(faces.crops[:26], synthetic_faces.crops[:26])  # the originals first
    assert np.array_equal(faces.crops[52:56], synthetic_faces.crops[26:])  # persons 14-15, as rendered
    assert np.abs(faces.crops[26:52].astype(int) - synthetic_faces.crops[:26]).mean() > 3.0  # the copies
    held_copies = faces.crops[56:].astype(int)
    assert np.abs(held_copies - synthetic_faces.crops[26:]).mean() > 3.0  # the held-out persons' own copies
    again = sim2real_faces(recipe, cache_dir=cache_dir, workers=1, progress=False)
    assert np.array_equal(faces.crops, again.crops)
    unrandomised = sim2real_faces(Sim2RealSpec(seeds=(0,), capture=Capture(), sessions=1, held_out_sessions=0),
                                  cache_dir=cache_dir, workers=1, progress=False)
    assert np.array_equal(unrandomised.crops, faces.crops[:56])
    with pytest.raises(ValueError, match="held_out_sessions"):
        Sim2RealSpec(held_out_sessions=-1)
    with pytest.raises(ValueError, match="held_out"):
        Sim2RealSpec(held_out=15)


def test_the_main_jobs_set_is_the_documented_recipe():
    """What docs/sim2real.md says the main job trains on: the calibrated geometry, a randomised studio per
    series on textured skin, 8 kornia sessions, 2 held-out persons of each of 3 exports."""
    from mjfrontal.data.sim2real import SIM2REAL_CAPTURE, SIM2REAL_GEOMETRY, Sim2RealSpec

    recipe = Sim2RealSpec()
    assert (recipe.seeds, recipe.sessions, recipe.held_out, recipe.held_out_sessions) == ((0, 1, 2), 8, 2, 2)
    geometry = {"tilt_gain": 0.6, "head_pitch": 20.0, "box_shift": 0.15, "box_raise": 0.06, "box_scale": 0.95}
    assert SIM2REAL_GEOMETRY == Capture(**geometry)  # rule 24-4's (docs/sim2real-recipe.md)
    assert recipe.capture == SIM2REAL_CAPTURE == Capture(**geometry, random_studio=True, texture=1.0)
