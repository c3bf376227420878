"""A photo studio for the procedural heads: the HPID's 384x288 frames of a head at (tilt, pan) and face boxes.

The camera follows the HPID's pose semantics, checked on the real images: the frame at (tilt, pan) is the head
seen from elevation -tilt and azimuth pan (from +x towards +y), looking at the head centre with the world up.
As in the HPID, where the person turned and the camera and lamps stood still, the lamps move with the camera.
"""
from __future__ import annotations

import math
import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "0")  # llvmpipe: one thread per process, so processes scale

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from .capture import DEFAULT_CAPTURE, Capture  # noqa: E402
from .head import HeadParams  # noqa: E402
from .mjcf import FacePoints, add_head  # noqa: E402

WIDTH, HEIGHT = 384, 288
DISTANCE = 1.0   # metres from the head centre
FOVY = 21.0      # degrees; with DISTANCE this frames the head as the HPID's photos do
BACKGROUND = (0.84, 0.85, 0.87)  # the plain wall (a uniform skybox)


def camera_pose(tilt: float, pan: float, distance: float = DISTANCE) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and rotation (columns: image right, image up, backwards) for HPID pose (tilt, pan)."""
    el, az = math.radians(-tilt), math.radians(pan)
    back = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    # world up projected on the image plane, written so that it stays defined at tilt = +-90
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    right = np.cross(-back, up)
    return distance * back, np.column_stack([right, up, back])


def _quat(r: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).ravel())
    return q


def studio_spec(params: HeadParams, width: int = WIDTH, height: int = HEIGHT, fovy: float = FOVY,
                session: np.random.Generator | None = None,
                texture: float = 0.0) -> tuple[mujoco.MjSpec, FacePoints]:
    """The studio scene: the head at the origin, a plain backdrop, a camera rig with key and fill lamps.

    With a ``session`` generator the backdrop and the lamps are drawn from it instead (see ``capture``);
    ``texture`` is the strength of the head's skin and hair textures (0: flat colours)."""
    spec = mujoco.MjSpec()
    spec.modelname = "studio"
    vis = spec.visual
    vis.global_.offwidth, vis.global_.offheight = width, height
    vis.quality.shadowsize, vis.quality.offsamples = 0, 0
    vis.quality.numslices, vis.quality.numstacks = 20, 12  # the primitives' tessellation
    vis.headlight.active = 1
    e = params.exposure
    vis.headlight.ambient = [0.24 * e] * 3
    vis.headlight.diffuse = [0.20 * e] * 3
    vis.headlight.specular = [0.0] * 3
    spec.stat.extent = 1.0
    vis.map.znear, vis.map.zfar = 0.05, 20.0
    head = spec.worldbody.add_body(name="head")
    face = add_head(head, spec, params, prefix="head_", texture=texture)
    rig = spec.worldbody.add_body(name="rig", mocap=True)
    rig.add_camera(name="camera", fovy=fovy)
    if session is not None:
        _random_session(spec, rig, session)
        return spec, face
    spec.add_texture(name="backdrop", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=64, height=64,
                     rgb1=list(BACKGROUND), rgb2=list(BACKGROUND))
    a, el = math.radians(params.key_light), math.radians(30)
    # In the rig (camera) frame x is image right, y up, z towards the camera; the head lies along -z.
    key = np.array([-math.sin(a) * math.cos(el), math.sin(el), math.cos(a) * math.cos(el)])
    fill = np.array([0.7 if a >= 0 else -0.7, 0.1, 1.0])  # low, from the other side
    rig.add_light(name="key", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, dir=list(-key / np.linalg.norm(key)),
                  diffuse=[0.60 * e] * 3, specular=[0.25] * 3, ambient=[0.0] * 3, castshadow=False)
    rig.add_light(name="fill", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, dir=list(-fill / np.linalg.norm(fill)),
                  diffuse=[0.16 * e] * 3, specular=[0.0] * 3, ambient=[0.0] * 3, castshadow=False)
    return spec, face


def _random_session(spec: mujoco.MjSpec, rig: mujoco.MjsBody, rng: np.random.Generator) -> None:
    """A backdrop and lamps drawn from ``rng``: grey level, tint and speckle of the wall; 1-3 lamps."""
    grey = rng.uniform(0.35, 0.95)
    tint = 1 + rng.normal(0, 0.04, 3)
    wall = np.clip(grey * tint, 0, 1)
    spec.add_texture(name="backdrop", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=128, height=128,
                     rgb1=list(wall), rgb2=list(np.clip(wall * rng.uniform(0.8, 1.1), 0, 1)),
                     mark=mujoco.mjtMark.mjMARK_RANDOM, random=float(rng.uniform(0.0, 0.08)),
                     markrgb=list(np.clip(wall * rng.uniform(0.6, 1.2), 0, 1)))
    vis = spec.visual
    level = rng.uniform(0.7, 1.3)
    vis.headlight.ambient = [rng.uniform(0.1, 0.35) * level] * 3
    vis.headlight.diffuse = [rng.uniform(0.05, 0.3) * level] * 3
    for i in range(int(rng.integers(1, 4))):
        a, el = math.radians(rng.uniform(-70, 70)), math.radians(rng.uniform(-20, 60))
        d = np.array([-math.sin(a) * math.cos(el), math.sin(el), math.cos(a) * math.cos(el)])
        warmth = rng.uniform(-0.08, 0.08)  # colour temperature: warm (+) or cool (-)
        colour = np.clip(rng.uniform(0.25, 0.7) * level * np.array([1 + warmth, 1.0, 1 - warmth]), 0, 1)
        rig.add_light(name=f"lamp{i}", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, dir=list(-d),
                      diffuse=list(colour), specular=[rng.uniform(0.0, 0.3)] * 3, ambient=[0.0] * 3,
                      castshadow=False)


class Studio:
    """Renders one head: ``render(tilt, pan)`` gives the RGB frame and the face box (x, y, w, h).

    ``capture`` says how a label is photographed (``capture.Capture``); with ``capture.random_studio`` the
    session's lamps and wall are drawn from ``session_seed`` (any ``numpy.random.default_rng`` seed)."""

    def __init__(self, params: HeadParams, width: int = WIDTH, height: int = HEIGHT,
                 distance: float = DISTANCE, fovy: float = FOVY, capture: Capture = DEFAULT_CAPTURE,
                 session_seed=None):
        if capture.random_studio and session_seed is None:
            raise ValueError("a randomised capture needs a session_seed (the series' seed)")
        self.capture = capture
        session = np.random.default_rng(session_seed) if capture.random_studio else None
        spec, self.face = studio_spec(params, width, height, fovy, session, capture.texture)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.width, self.height, self.distance = width, height, distance
        self.focal = 0.5 * height / math.tan(math.radians(fovy) / 2)
        try:
            self._renderer = mujoco.Renderer(self.model, height, width)
        except Exception as err:  # MuJoCo raises a bare FatalError without a usable GL context
            raise RuntimeError(f"could not create an offscreen OpenGL context (MUJOCO_GL="
                               f"{os.environ.get('MUJOCO_GL')!r}): {err}. Set MUJOCO_GL=egl (or import "
                               "mjfrontal.data.synthetic) before mujoco is first imported.") from err

    def _camera(self, tilt: float, pan: float) -> tuple[np.ndarray, np.ndarray]:
        pos, rot = camera_pose(*self.capture.angles(tilt, pan), self.distance)
        turn = self.capture.head_rotation()
        return turn @ pos, turn @ rot

    def render(self, tilt: float, pan: float) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        pos, rot = self._camera(tilt, pan)
        self.data.mocap_pos[0], self.data.mocap_quat[0] = pos, _quat(rot)
        mujoco.mj_forward(self.model, self.data)
        self._renderer.update_scene(self.data, camera="camera")
        frame = self._renderer.render()
        frame = cv2.GaussianBlur(frame, (0, 0), 0.6)  # the HPID's camera is not pixel sharp
        return frame, self.face_box(tilt, pan)

    def segmentation(self, tilt: float, pan: float) -> np.ndarray:
        """The geom id seen at each pixel of the frame at (tilt, pan); -1 for the backdrop."""
        pos, rot = self._camera(tilt, pan)
        self.data.mocap_pos[0], self.data.mocap_quat[0] = pos, _quat(rot)
        mujoco.mj_forward(self.model, self.data)
        self._renderer.enable_segmentation_rendering()
        try:
            self._renderer.update_scene(self.data, camera="camera")
            seg = self._renderer.render()
        finally:
            self._renderer.disable_segmentation_rendering()
        return np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)

    def geom_ids(self, prefix: str) -> list[int]:
        """Ids of the geoms whose name starts with ``prefix`` (e.g. "head_hair")."""
        names = (mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, i) or "" for i in range(self.model.ngeom))
        return [i for i, n in enumerate(names) if n.startswith(prefix)]

    def project(self, points: np.ndarray, tilt: float, pan: float) -> np.ndarray:
        """Pixel coordinates (column, row) of head-frame points seen from pose (tilt, pan)."""
        pos, rot = self._camera(tilt, pan)
        c = (np.asarray(points) - pos) @ rot
        depth = -c[:, 2]
        return np.column_stack([0.5 * self.width + self.focal * c[:, 0] / depth,
                                0.5 * self.height - self.focal * c[:, 1] / depth])

    def face_box(self, tilt: float, pan: float) -> tuple[int, int, int, int]:
        """The box (centre x, centre y, width, height) round the face points that face the camera."""
        pos, _ = self._camera(tilt, pan)
        pts, nrm = self.face
        visible = np.einsum("ij,ij->i", nrm, pos - pts) > 0
        uv = self.project(pts[visible] if visible.any() else pts, tilt, pan)  # all: the face is turned away
        (x0, y0), (x1, y1) = uv.min(0), uv.max(0)
        w = x1 - x0
        h = max(y1 - y0, 0.75 * w)  # seen steeply from above the face is flat; HPID's boxes stay squarer
        shift = self.capture.box_shift * np.sin(np.radians(pan)) * w
        cx, cy = int(round((x0 + x1) / 2 - shift)), int(round((y0 + y1) / 2 - self.capture.box_raise * h))
        cx, cy = min(max(cx, 1), self.width - 2), min(max(cy, 1), self.height - 2)
        w, h = w * self.capture.box_scale, h * self.capture.box_scale
        w = min(int(round(w)), 2 * min(cx, self.width - cx))
        h = min(int(round(h)), 2 * min(cy, self.height - cy))
        return cx, cy, max(w, 2), max(h, 2)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
