"""Viewer-free rollout videos: an agent flying the MuJoCo scene, rendered through dm_control, written to MP4.

Each frame is the drone camera beside a third-person view, the pose and the chosen action written on it, one
frame per decision (held ``hold`` frames so a 20-action episode lasts a few seconds). With the face detector in
the loop (an env made with ``crop="detector"``) the drone camera's panel is its wide frame with the detector's
box drawn on it (green: found in this frame; orange: the last box, kept; none: a blank crop), beside the 64 x 64
crop the agent sees, enlarged.
"""
from __future__ import annotations

import os
from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from tqdm.auto import tqdm

from ..envs.base import FrontalShotBase
from ..files import atomic_write

HEIGHT, DRONE_W, THIRD_W = 320, 320, 480  # multiples of 16, as H.264 wants
WIDE_W = 432  # the detector's wide frame (4:3) at HEIGHT, its 324 rows cut to 320
_BOX_COLOURS = {"detected": (0, 255, 0), "kept": (255, 160, 0)}
_GEOM = int(wrapper.mjbindings.enums.mjtObj.mjOBJ_GEOM)


class SceneCamera:
    """Renders the flown env's scene with dm_control's Physics, sharing the env's compiled models (the flown
    one, or a live head's render model: ``MujocoBackend.drawn`` says which)."""

    def __init__(self, env: FrontalShotBase):
        if env.backend_name != "mujoco":
            raise ValueError("videos need the flown scene: make the env with backend='mujoco'")
        self.backend = env.backend
        self._physics: dict[int, dm_mujoco.Physics] = {}
        self.drone_view = wrapper.MjvOption()  # what the drone camera films: the face, not the drone's own nose
        self.drone_view.geomgroup[:] = 0
        self.drone_view.geomgroup[1] = 1

    def physics(self, model) -> dm_mujoco.Physics:
        if id(model) not in self._physics:
            vis = model.vis.global_
            vis.offwidth, vis.offheight = max(vis.offwidth, DRONE_W, THIRD_W), max(vis.offheight, HEIGHT)
            self._physics[id(model)] = dm_mujoco.Physics.from_model(wrapper.MjModel(model))
        return self._physics[id(model)]

    def frame(self) -> np.ndarray:
        model, data, billboard = self.backend.drawn()
        physics = self.physics(model)
        physics.data.qpos[:], physics.data.qvel[:] = data.qpos, data.qvel
        physics.forward()
        bb = self.backend.scene.billboard_geom

        def face_the_camera(physics, scene):  # forward() put the billboard back in its body frame
            if not billboard:
                scene.nlight = 1  # as in the observation: a live head is lit by the headlight alone
                return
            for i in range(scene.ngeom):
                g = scene.geoms[i]
                if g.objtype == _GEOM and g.objid == bb:
                    g.pos[:], g.mat[:] = data.geom_xpos[bb], data.geom_xmat[bb].reshape(3, 3)

        # The env's own renderer made its GL context current since; dm_control believes its context still is
        # (it caches that per thread) and would draw into the wrong one: make it current for real.
        gl = physics.contexts.gl
        with gl.make_current() as ctx:
            ctx.call(gl._platform_make_current)
        drone = physics.render(HEIGHT, DRONE_W, camera_id="gimbal", scene_option=self.drone_view,
                               scene_callback=face_the_camera)
        third = physics.render(HEIGHT, THIRD_W, camera_id="third_person",
                               scene_callback=face_the_camera if billboard else None)
        return np.concatenate([drone, third], axis=1)


def detector_panels(crop, obs: np.ndarray) -> np.ndarray:
    """(HEIGHT, WIDE_W + DRONE_W, 3) uint8: the wide frame the detector was given, its box drawn, beside the
    crop the agent sees (``obs``, enlarged without smoothing); ``crop`` is the env's :class:`DetectorCrop`."""
    frame = crop.frame
    scale = WIDE_W / frame.shape[1]
    rows = int(round(frame.shape[0] * scale))
    wide = np.ascontiguousarray(cv2.resize(frame, (WIDE_W, rows), interpolation=cv2.INTER_AREA)[
        (rows - HEIGHT) // 2:(rows - HEIGHT) // 2 + HEIGHT])
    status, box = crop.last["crop"], crop.last["face_box"]
    if box is not None:
        x, y, w, h = (v * scale for v in box)
        y -= (rows - HEIGHT) // 2
        cv2.rectangle(wide, (int(round(x)), int(round(y))), (int(round(x + w)), int(round(y + h))),
                      _BOX_COLOURS[status], 2, cv2.LINE_AA)
    score = crop.last["face_score"]
    text = f"face {status}" + (f", score {score:+.2f}" if score is not None else "")
    cv2.putText(wide, text, (11, HEIGHT - 11), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(wide, text, (10, HEIGHT - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 0), 1, cv2.LINE_AA)
    seen = cv2.resize(obs, (DRONE_W, HEIGHT), interpolation=cv2.INTER_NEAREST)
    return np.concatenate([wide, seen], axis=1)


def _caption(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    frame = np.ascontiguousarray(frame)
    for row, text in enumerate(lines):
        org = (10, 26 + 24 * row)
        cv2.putText(frame, text, (org[0] + 1, org[1] + 1), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(frame, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 0), 1, cv2.LINE_AA)
    return frame


def record_rollout(agent, env: FrontalShotBase, out: str | os.PathLike, starts: list[dict], fps: int = 8,
                   hold: int = 4, progress: bool = True) -> Path:
    """Run ``agent`` greedily from each start (reset options) for the env's episode length; write an MP4
    (HEIGHT x DRONE_W + THIRD_W frames; HEIGHT x WIDE_W + DRONE_W + THIRD_W with the detector in the loop)."""
    out = Path(out)
    camera = SceneCamera(env)
    with atomic_write(out, suffix=".mp4") as tmp:  # FFMPEG knows the format by the name
        with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7, macro_block_size=16) as writer:
            for episode, options in enumerate(tqdm(starts, desc="video", unit="ep", disable=not progress)):
                obs, info = env.reset(options=options)
                action, total, truncated = "start", 0.0, False
                while True:
                    caption = [f"{agent.name}  episode {episode + 1}",
                               f"tilt {info['tilt']:+.0f}  pan {info['pan']:+.0f}  action: {action}",
                               f"return {total:+.2f}"]
                    if env.motion is not None:
                        caption[-1] += f"   head turned to {info['head_tilt']:+.0f}/{info['head_pan']:+.0f}"
                    frame = camera.frame()
                    if env.detector_crop is not None:  # the detector's view in place of the oracle camera's
                        frame = np.concatenate([detector_panels(env.detector_crop, obs), frame[:, DRONE_W:]], axis=1)
                    frame = _caption(frame, caption)
                    for _ in range(hold):
                        writer.append_data(frame)
                    if truncated:
                        break
                    a = agent.act(obs, info)
                    obs, reward, _, truncated, info = env.step(a)
                    action, total = env.last_action, total + reward
    return out
