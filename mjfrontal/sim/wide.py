"""The drone camera's wide frame: the whole scene at a fixed field of view, as a real drone's camera films it.

The observation camera (:mod:`.renderer`) is an oracle: it centres the face and zooms so that the face fills the
frame. The wide frame is what a face detector is given instead: the person (body, head) and the studio, from the
drone camera's position, at a fixed field of view, with the gimbal aimed at the head's centre (the orbit centre,
where a tracker would put the person's head, not the face box's centre) turned by an aiming error that the
caller draws. It is drawn from the same model and data as the observation (``FaceRenderer.drawn``): the billboard
turned to the camera, or the series' live head. A live head is lit by the drone's headlight alone, as in the
observation; the billboard scene keeps its studio lights (its face is emissive, so they leave the face as it is).
"""
from __future__ import annotations

import atexit
import math
import weakref
from dataclasses import dataclass

import mujoco
import numpy as np

from .renderer import _OFF_FLAGS, FaceRenderer
from .scene import Scene

_GROUPS = (0, 1)  # the studio and the person, and the face (billboard or live head); not the drone's own visuals


@dataclass(frozen=True)
class WideParams:
    """The wide frame: ``width`` x ``height`` pixels, ``fovy`` degrees of vertical field of view (fixed).

    The defaults show the head, the shoulders and the upper body at the nominal 1.5 m orbit, the face about
    70 px tall, so that the 64 x 64 crop of a face box is a slight downscale, as the HPID's crops are."""

    width: int = 480
    height: int = 360
    fovy: float = 30.0

    def __post_init__(self):
        for name in ("width", "height"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and 16 <= value <= 4096):
                raise ValueError(f"WideParams.{name} must be an int in [16, 4096], got {value!r}")
        if not (isinstance(self.fovy, (int, float)) and math.isfinite(self.fovy) and 1.0 <= self.fovy <= 120.0):
            raise ValueError(f"WideParams.fovy must be a number of degrees in [1, 120], got {self.fovy!r}")


_OPEN: weakref.WeakSet[WideCamera] = weakref.WeakSet()


@atexit.register
def _close_all() -> None:  # as renderer.py's: close GL contexts while the interpreter is intact
    for camera in list(_OPEN):
        camera.close()


class WideCamera:
    """Renders the wide frame of a scene's drone camera; one offscreen renderer per drawn model, made on first use."""

    def __init__(self, scene: Scene, renderer: FaceRenderer, params: WideParams | None = None):
        self.scene, self.faces, self.params = scene, renderer, params or WideParams()
        if not isinstance(self.params, WideParams):
            raise ValueError(f"params must be a WideParams, got {type(self.params).__name__}")
        self._opt = mujoco.MjvOption()
        self._opt.geomgroup[:] = [int(g in _GROUPS) for g in range(len(self._opt.geomgroup))]
        self._opt.sitegroup[:] = 0
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._renderers: dict[int, mujoco.Renderer] = {}
        _OPEN.add(self)

    def _renderer(self, model: mujoco.MjModel) -> mujoco.Renderer:
        r = self._renderers.get(id(model))
        if r is None:
            vis = model.vis.global_
            saved = vis.offwidth, vis.offheight
            vis.offwidth, vis.offheight = self.params.width, self.params.height  # read when the context is made
            try:
                r = mujoco.Renderer(model, self.params.height, self.params.width)
            finally:
                vis.offwidth, vis.offheight = saved
            for flag in _OFF_FLAGS:
                r.scene.flags[flag] = 0
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 1  # the live heads' plain wall where the studio ends
            self._renderers[id(model)] = r
        return r

    def aim(self, data: mujoco.MjData, yaw_error: float = 0.0, pitch_error: float = 0.0) -> tuple[float, float]:
        """Point the camera from the drone camera's position at the head centre, turned by the errors (deg):
        ``yaw_error`` about world z (positive: the aim swings counter-clockwise, seen from above, the head moves
        right in the frame), ``pitch_error`` upwards (the head moves down). Returns the camera's (azimuth,
        elevation) in degrees; world up stays up (a gimbal levels the camera)."""
        cam_pos = data.cam_xpos[self.scene.gimbal_cam]
        to_head = data.xpos[self.scene.head_body] - cam_pos
        dist = float(np.linalg.norm(to_head))
        azimuth = math.degrees(math.atan2(to_head[1], to_head[0])) + yaw_error
        elevation = min(max(math.degrees(math.asin(to_head[2] / dist)) + pitch_error, -89.0), 89.0)
        az, el = math.radians(azimuth), math.radians(elevation)
        forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        cam = self._camera
        cam.lookat[:] = cam_pos + dist * forward  # MuJoCo puts a free camera at lookat - distance * forward
        cam.distance, cam.azimuth, cam.elevation = dist, azimuth, elevation
        return azimuth, elevation

    def render(self, data: mujoco.MjData, yaw_error: float = 0.0, pitch_error: float = 0.0) -> np.ndarray:
        """The (height, width, 3) uint8 RGB wide frame at the flown ``data``'s state."""
        if self._renderers is None:
            raise RuntimeError("the wide camera is closed")
        model, drawn = self.faces.drawn(data)  # the billboard turned to the camera, or the live head synced
        self.aim(drawn, yaw_error, pitch_error)
        r = self._renderer(model)
        vis = model.vis.global_
        saved = vis.fovy
        vis.fovy = self.params.fovy  # a free camera's field of view is the model's global one
        try:
            r.update_scene(drawn, self._camera, self._opt)
        finally:
            vis.fovy = saved
        if self.scene.live_heads is not None:
            r.scene.nlight = 1  # the headlight alone (MuJoCo lists it first), as the live observation is lit
        return r.render()

    def close(self) -> None:
        for r in (self._renderers or {}).values():
            r.close()
        self._renderers = None
        _OPEN.discard(self)
