"""Offscreen rendering of the drone's gimbal camera (the observation) and of a larger two-panel view.

The observation pass is tuned to be pixel-faithful and cheap: only the billboard's geom group is drawn, with
no lights (the face material is fully emissive, so a texel reaches the frame unchanged), no MSAA and no
shadows, into an offscreen buffer of exactly the frame size (set by scene.py). The billboard is framed each
frame: its mesh (which grid cell) and material (which series) are picked from the drone's actual pose in the
head frame, it is turned to face the camera, and with ``auto_zoom`` the field of view follows the distance
so that the billboard exactly fills the frame.

Live heads: the head of each series is drawn from its own render model (``Scene.live_heads``), made on its
first frame with its own renderers; each frame copies the flown state into it first (:meth:`FaceRenderer._target`).
A look (:mod:`mjfrontal.sim.look`, ``set_look``) randomises the live render: the render model's head colours and
wall, the scene's lamps after each update_scene, the camera's frame and zoom, and the observation's image effects.

Which OpenGL backend is used is MuJoCo's choice from $MUJOCO_GL (egl, osmesa, glfw), read when mujoco is
first imported; mjfrontal.sim defaults it to egl. No GL context is made before the first frame (or view), so
an env built and closed in a parent process (as Gymnasium's AsyncVectorEnv does, to read the spaces) leaves
nothing for its forked workers to inherit: each worker makes its own contexts.
"""
from __future__ import annotations

import atexit
import math
import os
import weakref

import mujoco
import numpy as np

from .look import Look
from .orbit import PANS, nearest_grid_index
from .params import SimParams
from .scene import Scene

_OBS_GROUP = 1  # the billboard's geom group (see assets/scene.xml)
_SKIN, _HAIR = ("skin", "skin_dark", "lips"), ("hair", "brow", "beard")  # a live head's material parts
_OFF_FLAGS = (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX,
              mujoco.mjtRndFlag.mjRND_FOG, mujoco.mjtRndFlag.mjRND_HAZE)


# Renderers still open at exit are closed while the interpreter is intact: left to garbage collection at
# shutdown, MuJoCo's OSMesa context fails to free itself and prints noise to stdout.
_OPEN: weakref.WeakSet[FaceRenderer] = weakref.WeakSet()


@atexit.register
def _close_all() -> None:
    for r in list(_OPEN):
        r.close()


def _renderer(model: mujoco.MjModel, size: int) -> mujoco.Renderer:
    try:
        renderer = mujoco.Renderer(model, size, size)
    except Exception as err:  # MuJoCo raises a bare FatalError without a usable GL context
        raise RuntimeError(
            f"could not create an offscreen OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}): {err}. "
            "Headless machines need MUJOCO_GL=egl (or osmesa, with libosmesa6) set before mujoco is first "
            "imported; importing mjfrontal.sim first sets egl by default.") from err
    for flag in _OFF_FLAGS:  # scene flags persist across update_scene calls
        renderer.scene.flags[flag] = 0
    return renderer


def _options(groups) -> mujoco.MjvOption:
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = [1 if g in groups else 0 for g in range(len(opt.geomgroup))]
    opt.sitegroup[:] = 0
    return opt


def _fixed_camera(cam_id: int) -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
    cam.fixedcamid = cam_id
    return cam


class FaceRenderer:
    """Renders a scene's gimbal camera as the observation, and on demand a drone + third-person view."""

    def __init__(self, scene: Scene, params: SimParams):
        self.scene, self.params = scene, params
        m = scene.model
        size = params.obs_size
        if m.vis.global_.offwidth != size or m.vis.global_.offheight != size:
            raise ValueError("the scene's offscreen buffer must be the observation size (build it with the same "
                             "SimParams)")
        self._obs_opt = _options({_OBS_GROUP})
        self._view_opt = _options({0, 1, 2})
        self._gimbal = _fixed_camera(scene.gimbal_cam)
        self._third = _fixed_camera(scene.third_person_cam)
        live = scene.live_heads is not None
        self._half = 0.5 * (params.live_frame if live else params.face_size)
        # lights kept after update_scene (which adds the model's lights back each time): none for the emissive
        # billboard; the live heads keep only the headlight (MuJoCo lists it first), which moves with the camera
        self._nlight = 1 if live else 0
        self._wall = int(live)  # the skybox: the plain wall behind a live head
        self._mesh_rot = tuple(scene.billboard_rot.ravel().tolist())
        self._mesh_off = tuple(scene.billboard_off.tolist())
        # what is drawn: the scene's own model (billboard), else one target per live series; each made on its first
        # frame, so that a process that only builds an env (a vector env's parent, before it forks) has no context
        self._live = live
        self._billboard: _Target | None = None
        self._live_targets: dict[int, _Target] = {}
        self._open = True
        self.series = 0  # the series shown: its atlas on the billboard, or (live heads) its head
        self.cell = (0, 0)
        self.look: Look | None = None
        self._frames = None
        _OPEN.add(self)

    def set_look(self, look: Look | None) -> None:
        """Randomise the live render with ``look`` from the next frame on (None: the plain render). Its image
        effects' noise restarts from the look's seed."""
        if look is not None and not self._live:
            raise ValueError("a look randomises the live 3D heads' render; this scene shows the face billboard")
        self.look, self._frames = look, None if look is None else look.frames()

    def _target(self, data: mujoco.MjData) -> tuple[_Target, mujoco.MjData]:
        """What to draw now and the data to draw it at: the scene's model at ``data`` (billboard); the current
        series' render model at ``data``'s state, copied into its own data (live)."""
        if not self._live:
            if self._billboard is None:
                m = self.scene.model
                self._billboard = _Target(m, None, _renderer(m, self.params.obs_size))
            return self._billboard, data
        t = self._live_targets.get(self.series)
        if t is None:
            model = self.scene.live_heads.model(self.series)
            t = self._live_targets[self.series] = _Target(model, mujoco.MjData(model),
                                                          _renderer(model, self.params.obs_size))
            t.obs.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = self._wall
            t.keep_plain(f"live{self.series}_")
        if t.look is not self.look:
            t.dress(self.look)
        m, rm, rd = self.scene.model, t.model, t.data
        head, cam = self.scene.head_body, self.scene.gimbal_cam
        rd.qpos[:] = data.qpos
        rm.body_quat[head] = m.body_quat[head]
        rm.cam_fovy[cam] = m.cam_fovy[cam] if self.look is None else m.cam_fovy[cam] * self.look.fov_gain
        mujoco.mj_kinematics(rm, rd)
        mujoco.mj_camlight(rm, rd)
        if self.look is not None:  # rolled and re-aimed in its own frame
            rd.cam_xmat[cam] = (rd.cam_xmat[cam].reshape(3, 3) @ self.look.camera).ravel()
        return t, rd

    def drawn(self, data: mujoco.MjData) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The model and data that the observation is drawn from at ``data``'s state: the flown ones on the
        billboard; for live heads the current series' render model, its data synced to ``data`` (the flown
        model holds no head: a tool that draws the scene itself, such as a video, draws this one)."""
        self.frame_billboard(data)
        target, drawn = self._target(data)
        return target.model, drawn

    def frame_billboard(self, data: mujoco.MjData) -> None:
        """Point the billboard at the drone camera and show the face of the nearest grid pose.

        Needs the data's kinematics and cameras up to date (mj_kinematics + mj_camlight). It writes the
        billboard's world pose into ``data`` (derived quantities that the next mj_step recomputes anyway)."""
        sc, m = self.scene, self.scene.model
        cam, head, bb = sc.gimbal_cam, sc.head_body, sc.billboard_geom
        cx, cy, cz = data.cam_xpos[cam].tolist()
        hx, hy, hz = data.xpos[head].tolist()
        h = data.xmat[head].tolist()
        dx, dy, dz = cx - hx, cy - hy, cz - hz  # drone camera seen from the head centre
        x = h[0] * dx + h[3] * dy + h[6] * dz  # head frame: R^T d
        y = h[1] * dx + h[4] * dy + h[7] * dz
        z = h[2] * dx + h[5] * dy + h[8] * dz
        horiz = math.sqrt(x * x + y * y)
        dist = math.sqrt(horiz * horiz + z * z)
        tilt, pan = -math.degrees(math.atan2(z, horiz)), math.degrees(math.atan2(y, x))
        ti, pi = nearest_grid_index(tilt, pan)
        self.cell = (ti, pi)
        m.geom_dataid[bb] = sc.cell_mesh0 + ti * len(PANS) + pi
        m.geom_matid[bb] = sc.series_material0 + self.series
        if self.params.auto_zoom:
            m.cam_fovy[cam] = math.degrees(2.0 * math.atan(self._half / dist))
        # Billboard frame = camera frame (x right, y up, z towards the camera), times the mesh's own frame.
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = data.cam_xmat[cam].tolist()
        b00, b01, b02, b10, b11, b12, b20, b21, b22 = self._mesh_rot
        data.geom_xmat[bb] = (
            c00 * b00 + c01 * b10 + c02 * b20, c00 * b01 + c01 * b11 + c02 * b21, c00 * b02 + c01 * b12 + c02 * b22,
            c10 * b00 + c11 * b10 + c12 * b20, c10 * b01 + c11 * b11 + c12 * b21, c10 * b02 + c11 * b12 + c12 * b22,
            c20 * b00 + c21 * b10 + c22 * b20, c20 * b01 + c21 * b11 + c22 * b21, c20 * b02 + c21 * b12 + c22 * b22)
        ox, oy, oz = self._mesh_off
        data.geom_xpos[bb] = (hx + c00 * ox + c01 * oy + c02 * oz, hy + c10 * ox + c11 * oy + c12 * oz,
                              hz + c20 * ox + c21 * oy + c22 * oz)

    def observation(self, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """The gimbal camera's (obs_size, obs_size, 3) uint8 RGB frame."""
        if not self._open:
            raise RuntimeError("the renderer is closed")
        self.frame_billboard(data)
        target, data = self._target(data)
        frame = self._render_face(target.obs, data, out)
        if self._frames is None:
            return frame
        if out is None:
            return self._frames(frame)
        out[...] = self._frames(frame)
        return out

    def _render_face(self, renderer: mujoco.Renderer, data, out=None) -> np.ndarray:
        renderer.update_scene(data, self._gimbal, self._obs_opt)
        renderer.scene.nlight = self._nlight
        if self.look is not None:
            self._light(renderer.scene, data)
        return renderer.render(out=out)

    def _light(self, scn: mujoco.MjvScene, data: mujoco.MjData) -> None:
        """The look's lamps in the scene: the headlight (listed first) tinted, and its lamps, fixed to the camera."""
        look, cam = self.look, self.scene.gimbal_cam
        scn.lights[0].ambient[:], scn.lights[0].diffuse[:] = look.headlight
        rot, pos = data.cam_xmat[cam].reshape(3, 3), data.cam_xpos[cam]
        for i, (to_head, colour, specular) in enumerate(look.lamps, start=1):
            light = scn.lights[i]
            light.type, light.headlight, light.castshadow = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, 0, 0
            light.pos[:], light.dir[:] = pos, rot @ to_head
            light.ambient[:], light.diffuse[:], light.specular[:] = 0.0, colour, specular
            light.attenuation[:], light.cutoff, light.exponent = (1.0, 0.0, 0.0), 180.0, 0.0
        scn.nlight = 1 + len(look.lamps)

    def view(self, data: mujoco.MjData) -> np.ndarray:
        """(view_size, 2 view_size, 3) uint8: the drone camera (as the observation, larger) beside a lit
        third-person view of the scene."""
        if not self._open:
            raise RuntimeError("the renderer is closed")
        self.frame_billboard(data)
        target, data = self._target(data)
        if target.view is None:
            target.view = self._make_view_renderer(target.model)
            target.view.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = self._wall
        drone = self._render_face(target.view, data)
        target.view.update_scene(data, self._third, self._view_opt)
        third = target.view.render()
        return np.concatenate([drone, third], axis=1)

    def _make_view_renderer(self, m: mujoco.MjModel) -> mujoco.Renderer:
        size = self.params.view_size
        vis = m.vis.global_
        saved = vis.offwidth, vis.offheight
        vis.offwidth = vis.offheight = size  # read when the renderer's context is made; restored at once
        try:
            return _renderer(m, size)
        finally:
            vis.offwidth, vis.offheight = saved

    def close(self) -> None:
        targets = [self._billboard, *self._live_targets.values()]
        for r in [r for t in targets if t is not None for r in (t.obs, t.view)]:
            if r is not None:
                r.close()
        self._billboard, self._live_targets, self._open = None, {}, False
        _OPEN.discard(self)


class _Target:
    """A model that is drawn, the data it is drawn at (None: the flown data itself), its observation renderer
    and (made on the first view) its larger view renderer."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None, obs: mujoco.Renderer):
        self.model, self.data, self.obs, self.view = model, data, obs, None
        self.look: Look | None = None  # the look its model is dressed in

    def keep_plain(self, prefix: str) -> None:
        """Remember the plain head colours and wall of a live head's model (materials named ``prefix + part``)."""
        m = self.model
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MATERIAL, i) or "" for i in range(m.nmat)]
        self.skin = [i for i, n in enumerate(names) if n[len(prefix):] in _SKIN and n.startswith(prefix)]
        self.hair = [i for i, n in enumerate(names) if n[len(prefix):] in _HAIR and n.startswith(prefix)]
        self.head = [i for i, n in enumerate(names) if n.startswith(prefix)]
        tex = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXTURE, "live_wall")
        size = m.tex_width[tex] * m.tex_height[tex] * m.tex_nchannel[tex]
        self.wall_tex, self.wall = tex, slice(m.tex_adr[tex], m.tex_adr[tex] + size)
        self.plain = m.mat_rgba.copy(), m.mat_specular.copy(), m.tex_data[self.wall].copy()

    def dress(self, look: Look | None) -> None:
        """Set the model's head colours and wall to ``look``'s (None: the plain ones) and upload the wall."""
        m, (rgba, specular, wall) = self.model, self.plain
        m.mat_rgba[:], m.mat_specular[:] = rgba, specular
        if look is not None:
            m.mat_rgba[self.skin, :3] = np.clip(rgba[self.skin, :3] * look.skin, 0, 1)
            m.mat_rgba[self.hair, :3] = np.clip(rgba[self.hair, :3] * look.hair, 0, 1)
            m.mat_specular[self.head] = np.clip(specular[self.head] * look.shine, 0, 1)
            wall = look.wall.ravel()
        m.tex_data[self.wall] = wall
        for r in (self.obs, self.view):
            if r is not None:  # a renderer's GL context holds its own copy of the textures
                r._gl_context.make_current()  # mujoco.Renderer has no public upload of a changed texture
                mujoco.mjr_uploadTexture(m, r._mjr_context, self.wall_tex)
        self.look = look
