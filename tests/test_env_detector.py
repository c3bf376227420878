"""The detector-in-the-loop observation (crop="detector"): the drone camera's wide frame, dlib's face detector, the
paper's crop of its box, the fallback when it finds nothing. Real MuJoCo frames and the real detector, on the
built-in procedural heads (live 3D heads)."""
from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from mjfrontal.data.detector import FaceDetector, crop_box
from mjfrontal.envs import FrontalShotContinuousEnv, FrontalShotEnv
from mjfrontal.envs.backends import LookupBackend
from mjfrontal.envs.crop import DetectorCrop

KEYS = {"tilt", "pan", "error", "series", "subject", "drone_tilt", "drone_pan", "head_tilt", "head_pan"}


def _same(a, b) -> bool:
    """Equal bit for bit: arrays by value and dtype, dicts and sequences item by item."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.asarray(a).dtype == np.asarray(b).dtype and np.array_equal(a, b)
    if isinstance(a, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("env_class", [FrontalShotEnv, FrontalShotContinuousEnv])
def test_detector_env_passes_gymnasium_and_sb3_checkers(synthetic_faces, env_class):
    env = env_class(faces=synthetic_faces, crop="detector", max_episode_steps=5)
    try:
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
        obs, info = env.reset(seed=0)
        assert obs.shape == (64, 64, 3) and obs.dtype == np.uint8 and env.observation_space.contains(obs)
        assert info["crop"] in ("detected", "kept", "blank")
    finally:
        env.close()


def _episode(env, seed: int, actions, options: dict | None = None) -> list:
    out = [env.reset(seed=seed, options=options)]
    for a in actions:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs, reward, terminated, truncated, info))
    return out


@pytest.mark.parametrize("env_class,actions", [
    (FrontalShotEnv, [4, 3, 1, 2, 0, 4]),
    (FrontalShotContinuousEnv, [np.array([0.5, -1.0], np.float32), np.array([-0.3, 0.8], np.float32)] * 3)])
def test_detector_env_is_deterministic_per_seed(synthetic_faces, env_class, actions):
    kwargs = dict(faces=synthetic_faces, split="all", crop="detector", head_motion="random_walk")
    a, b = env_class(**kwargs), env_class(**kwargs)
    try:
        near = {"tilt": 0.0, "pan": 15.0}  # near frontal, where the detector finds the face
        first, again = _episode(a, 7, actions, near), _episode(b, 7, actions, near)
        assert _same(first, again)  # observations, rewards and infos (box, score, crop) bit for bit
        assert _same(_episode(a, 7, actions, near), first)  # the same env, reseeded
        boxes = [step[-1]["face_box"] for step in first]
        assert any(box is not None for box in boxes)  # the face was found: the detector, not the blank frame
        other = _episode(a, 8, actions, near)
        assert not _same(other, first)  # another seed: another series, head walk and aiming error
    finally:
        a.close()
        b.close()


def test_aiming_error_moves_the_box_and_leaves_the_episode(synthetic_faces):
    """The aiming error has a generator of its own: the starts are those of the annotated env with the same seed,
    and the box moves with the error (none: the head centre is the frame's centre)."""
    start = {"series": 2, "tilt": 0.0, "pan": 0.0}
    still = FrontalShotEnv(faces=synthetic_faces, crop="detector", aim_error=(0.0, 0.0))
    aimed = FrontalShotEnv(faces=synthetic_faces, crop="detector", aim_error=(3.0, 1.0))
    annotated = FrontalShotEnv(faces=synthetic_faces)
    try:
        _, i0 = still.reset(seed=1, options=start)
        _, i1 = aimed.reset(seed=1, options=start)
        assert i0["crop"] == i1["crop"] == "detected"
        x, y, w, h = i0["face_box"]
        width, height = still.backend.wide.params.width, still.backend.wide.params.height
        assert abs(x + w / 2 - width / 2) < 0.2 * width and abs(y + h / 2 - height / 2) < 0.25 * height
        assert i0["face_box"] != i1["face_box"]
        for seed in (3, 4):  # the drawn starts are the annotated env's
            _, a = aimed.reset(seed=seed)
            _, b = annotated.reset(seed=seed)
            assert {k: a[k] for k in KEYS} == b
    finally:
        for env in (still, aimed, annotated):
            env.close()


def test_the_crop_is_the_detectors_box_on_the_wide_frame(synthetic_faces):
    env = FrontalShotEnv(faces=synthetic_faces, crop="detector")
    try:
        obs, info = env.reset(seed=0, options={"series": 0, "tilt": 0.0, "pan": 0.0})
        frame = env.detector_crop.frame
        assert frame.shape == (360, 480, 3) and frame.dtype == np.uint8
        found = FaceDetector()(frame)
        assert info["crop"] == "detected" and info["face_score"] == found.score
        assert info["face_box"] == (found.x, found.y, found.w, found.h)
        assert np.array_equal(obs, crop_box(frame, found))
        assert not np.array_equal(obs, env.backend.observation())  # not the oracle crop
    finally:
        env.close()


def test_fallback_when_the_detector_misses_a_profile(synthetic_faces):
    """Measured (aiming error off): dlib's frontal detector finds procedural head 0 at tilt 0 from pan 0 (score
    0.99) to 30 (-0.42), and not from 45 on. Flying there from the frontal view keeps the last box, or blanks."""
    start = {"series": 0, "tilt": 0.0, "pan": 0.0}
    keep = FrontalShotEnv(faces=synthetic_faces, crop="detector", aim_error=(0.0, 0.0))
    blank = FrontalShotEnv(faces=synthetic_faces, crop="detector", aim_error=(0.0, 0.0), fallback="blank")
    try:
        obs, info = keep.reset(seed=0, options=start)
        assert info["crop"] == "detected"
        last = info["face_box"]
        infos = [keep.step(4)[-1] for _ in range(3)]  # right: pan 15, 30, 45
        assert infos[-1]["pan"] == 45.0
        assert FaceDetector()(keep.detector_crop.frame) is None  # the detector fails there
        assert infos[-1]["crop"] == "kept" and infos[-1]["face_score"] is None
        found = [i["face_box"] for i in [info, *infos] if i["crop"] == "detected"]
        assert infos[-1]["face_box"] == found[-1] and last == found[0]
        obs = keep._observe()  # the same pose again: the kept box cropped from the new frame
        x, y, w, h = keep.detector_crop.last["face_box"]
        from mjfrontal.data.detector import Detection

        assert np.array_equal(obs, crop_box(keep.detector_crop.frame, Detection(x, y, w, h, 0.0)))

        blank.reset(seed=0, options=start)
        infos = [blank.step(4)[-1] for _ in range(3)]
        assert infos[-1]["crop"] == "blank" and infos[-1]["face_box"] is None
        obs = blank.step(0)[0]
        assert not obs.any()  # all zero

        # a new episode forgets the box: a profile start has none to keep
        obs, info = keep.reset(seed=0, options={"series": 0, "tilt": 0.0, "pan": 90.0})
        assert info["crop"] == "blank" and info["face_box"] is None and not obs.any()
    finally:
        keep.close()
        blank.close()


def test_default_crop_is_the_annotated_one(synthetic_faces):
    """crop="annotated" (the default) is the backend's own observation and the infos keep their keys."""
    env = FrontalShotEnv(faces=synthetic_faces)
    named = FrontalShotEnv(faces=synthetic_faces, crop="annotated", fallback="blank", aim_error=(5.0, 5.0))
    try:
        assert env.detector_crop is None and env.crop == "annotated"
        obs, info = env.reset(seed=5)
        assert set(info) == KEYS and np.array_equal(obs, env.backend.observation())
        for a in (4, 1, 0):
            obs, _, _, _, info = env.step(a)
            assert set(info) == KEYS | {"flight"} and np.array_equal(obs, env.backend.observation())
        assert _same(_episode(env, 5, [4, 1, 0]), _episode(named, 5, [4, 1, 0]))
    finally:
        env.close()
        named.close()


def test_detector_crop_inputs_are_checked(synthetic_faces):
    with pytest.raises(ValueError, match="detector-crop data set"):
        FrontalShotEnv(faces=synthetic_faces, backend="lookup", crop="detector")
    with pytest.raises(ValueError, match="crop must be one of"):
        FrontalShotEnv(faces=synthetic_faces, backend="lookup", crop="box")
    with pytest.raises(ValueError, match="fallback must be one of"):
        FrontalShotEnv(faces=synthetic_faces, backend="lookup", fallback="last")
    with pytest.raises(ValueError, match=r"aim_error\[1\] must be in \[0, 30\]"):
        FrontalShotEnv(faces=synthetic_faces, backend="lookup", aim_error=(1.0, -1.0))
    with pytest.raises(ValueError, match="aim_error must be"):
        FrontalShotEnv(faces=synthetic_faces, backend="lookup", aim_error=(1.0,))
    with pytest.raises(TypeError, match="aim_error must be"):
        FrontalShotEnv(faces=synthetic_faces, backend="lookup", aim_error=2.0)


def test_the_lookup_backend_says_what_it_cannot_do(synthetic_faces):
    # the Backend protocol's calls that only a rendering backend can answer: a ValueError naming why, not a
    # missing attribute (the detector crop, the live look and a video reach for them)
    backend = LookupBackend(synthetic_faces)
    for call in (backend.wide_frame, backend.drawn, lambda: backend.set_look(object())):
        with pytest.raises(ValueError, match="the lookup backend replays"):
            call()
    backend.set_look(None)  # the plain render: nothing to take off
    crop = DetectorCrop(backend)
    crop.seed(np.random.default_rng(0))
    crop.reset()
    with pytest.raises(ValueError, match="no wide camera frame"):
        crop.observation()


def test_video_draws_the_detectors_box_beside_the_agents_crop(synthetic_faces, tmp_path):
    import cv2
    import imageio.v2 as imageio

    from mjfrontal.agents import OracleAgent
    from mjfrontal.evaluation.video import DRONE_W, HEIGHT, THIRD_W, WIDE_W, record_rollout

    env = FrontalShotEnv(faces=synthetic_faces, crop="detector", aim_error=(0.0, 0.0), max_episode_steps=1)
    try:
        out = record_rollout(OracleAgent(), env, tmp_path / "det.mp4", [{"series": 0, "tilt": 0, "pan": 0}],
                             hold=1, progress=False)
        last_obs, last = env._observe(), dict(env.detector_crop.last)  # the same pose and frame again: the same crop
    finally:
        env.close()
    frames = [f for f in imageio.get_reader(out)]
    assert len(frames) == 2 and frames[-1].shape == (HEIGHT, WIDE_W + DRONE_W + THIRD_W, 3)
    seen = cv2.resize(frames[-1][:, WIDE_W:WIDE_W + DRONE_W], (64, 64), interpolation=cv2.INTER_AREA)
    assert np.abs(seen[24:].astype(int) - last_obs[24:]).mean() < 12  # the crop the agent saw, enlarged
    assert last["crop"] == "detected"
    x, y, w, h = (v * WIDE_W / 480 for v in last["face_box"])
    y -= 2  # the wide frame's 324 rows at this width are cut to 320
    edge = frames[-1][int(y) + 1:int(y + h) - 1, int(x)].astype(int)  # the box's left side: green
    assert (edge[:, 1] > 150).mean() > 0.8 and (edge[:, 0] < 120).mean() > 0.8
