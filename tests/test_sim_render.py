"""Rendering: the 64 x 64 observation is the face image of the drone's pose, pixel for pixel; the view."""
import itertools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjfrontal.sim import MujocoBackend, SimParams
from mjfrontal.sim.orbit import PANS, TILTS
from mjfrontal.sim.scene import check_faces

GRID = list(itertools.product(range(len(TILTS)), range(len(PANS))))
N_SERIES = 2


def synthetic_faces(n_series=N_SERIES, seed=0) -> np.ndarray:
    """A distinct random image per pose: any flip, shift, blur or mix-up shows in the pixels."""
    return np.random.default_rng(seed).integers(0, 256, (n_series, 7, 13, 64, 64, 3), dtype=np.uint8)


@pytest.fixture(scope="module")
def faces():
    return synthetic_faces()


@pytest.fixture(scope="module")
def backend(faces):
    b = MujocoBackend(faces)
    yield b
    b.close()


def mad(a, b) -> float:
    return float(np.abs(a.astype(np.int16) - b.astype(np.int16)).mean())


def assert_right_images(frames, faces, keys):
    """Each frame is nearest (L2) to its own source image among all the series' images."""
    src = faces.reshape(-1, 64 * 64 * 3).astype(np.float32)
    got = np.stack(frames).reshape(len(frames), -1).astype(np.float32)
    d2 = (got ** 2).sum(1)[:, None] - 2 * got @ src.T + (src ** 2).sum(1)[None, :]
    own = [s * 91 + ti * 13 + pi for s, ti, pi in keys]
    assert list(d2.argmin(1)) == own


def test_observation_is_the_face_at_every_reset_pose(backend, faces):
    frames, keys, worst = [], [], 0.0
    for s in range(N_SERIES):
        for ti, pi in GRID:
            backend.reset(s, TILTS[ti], PANS[pi])
            obs = backend.observation()
            assert obs.shape == (64, 64, 3) and obs.dtype == np.uint8
            worst = max(worst, mad(obs, faces[s, ti, pi]))
            frames.append(obs)
            keys.append((s, ti, pi))
    assert worst < 0.5
    assert_right_images(frames, faces, keys)


def test_observation_is_the_face_after_flying_to_every_pose(backend, faces):
    """Fly a boustrophedon over the whole grid; each settled frame is its pose's image."""
    frames, keys, worst = [], [], 0.0
    for s in range(N_SERIES):
        backend.reset(s, TILTS[0], PANS[0])
        for ti in range(len(TILTS)):
            pans = range(len(PANS)) if ti % 2 == 0 else reversed(range(len(PANS)))
            for pi in pans:
                metrics = backend.move_to(TILTS[ti], PANS[pi])
                assert metrics["settled"]
                obs = backend.observation()
                worst = max(worst, mad(obs, faces[s, ti, pi]))
                frames.append(obs)
                keys.append((s, ti, pi))
    assert worst < 0.5
    assert_right_images(frames, faces, keys)


def test_the_image_shown_is_the_nearest_grid_pose_of_the_actual_pose(backend, faces):
    backend.reset(1, 0, 0)
    backend.fly_rates(0.0, 30.0, 0.8)  # the drone ends between grid poses
    tilt, pan = backend.pose()
    obs = backend.observation()
    ti = int(np.argmin([abs(t - tilt) for t in TILTS]))
    pi = int(np.argmin([abs(p - pan) for p in PANS]))
    assert pan > 7.5 and mad(obs, faces[1, ti, pi]) < 0.5


def test_fixed_field_of_view_fills_the_frame_at_the_nominal_radius(faces):
    with MujocoBackend(faces[:1], SimParams(auto_zoom=False)) as b:
        for ti, pi in [(3, 6), (0, 0), (6, 12), (2, 9)]:
            b.reset(0, TILTS[ti], PANS[pi])  # exactly on the nominal sphere
            assert mad(b.observation(), faces[0, ti, pi]) < 0.5


def test_rotated_head(faces):
    with MujocoBackend(faces[:1], SimParams(head_yaw=40.0)) as b:
        b.reset(0, 15, -30)
        assert b.pose() == (pytest.approx(15), pytest.approx(-30))
        assert mad(b.observation(), faces[0, TILTS.index(15), PANS.index(-30)]) < 0.5
        b.move_to(15, -15)
        assert mad(b.observation(), faces[0, TILTS.index(15), PANS.index(-15)]) < 0.5


def test_view(backend):
    backend.reset(0, -30, 45)
    view = backend.view()
    size = backend.params.view_size
    assert view.shape == (size, 2 * size, 3) and view.dtype == np.uint8
    third = view[:, size:]
    assert third.std() > 10  # a lit scene, not a blank frame
    assert backend.observation().shape == (64, 64, 3)  # the observation still works after a view


def test_bad_faces_are_named():
    with pytest.raises(ValueError, match=r"uint8 RGB array of shape \(n_series, 7, 13, 64, 64, 3\)"):
        check_faces(np.zeros((2, 7, 13, 64, 64, 3), np.float32))
    with pytest.raises(ValueError, match=r"got shape \(2, 7, 12, 64, 64, 3\)"):
        check_faces(np.zeros((2, 7, 12, 64, 64, 3), np.uint8))
    with pytest.raises(ValueError, match="got list"):
        MujocoBackend([[0]])


def test_bad_series_is_named(backend):
    with pytest.raises(ValueError, match=r"series must be an int in \[0, 2\)"):
        backend.reset(2, 0, 0)


@pytest.mark.usefixtures("need_osmesa")
def test_osmesa_backend_renders_the_same():
    code = ("import numpy as np; from mjfrontal.sim import MujocoBackend;"
            "f = np.random.default_rng(3).integers(0, 256, (1, 7, 13, 64, 64, 3), dtype=np.uint8);"
            "b = MujocoBackend(f); b.reset(0, 30, -45);"
            "print('MAD', np.abs(b.observation().astype(int) - f[0, 5, 3]).mean()); b.close()")
    env = dict(os.environ, MUJOCO_GL="osmesa", PYOPENGL_PLATFORM="osmesa")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.returncode == 0, out.stderr
    line = next(x for x in out.stdout.splitlines() if x.startswith("MAD "))
    assert float(line.split()[1]) < 0.5
