"""Render the scene figures of the README: a third-person view of the drone on its orbit and drone-camera frames.

    python docs/make_figures.py --hpid ../shared/hpid      # writes docs/scene.png and docs/drone_camera.png
"""
import argparse
from pathlib import Path

import cv2
import mujoco  # noqa: E402
import numpy as np

from mjfrontal.data import PANS, TILTS, load_faces  # mjfrontal first: it sets MUJOCO_GL before mujoco loads
from mjfrontal.envs import FrontalShotEnv
from mjfrontal.sim.orbit import pose_to_position

OUT = Path(__file__).resolve().parent


def scene_png(env: FrontalShotEnv, path: Path, size=(720, 1080)) -> None:
    backend = env.backend
    m, d = backend.scene.model, backend.data
    m.vis.global_.offheight, m.vis.global_.offwidth = size
    renderer = mujoco.Renderer(m, *size)
    cam = mujoco.MjvCamera()
    cam.type, cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = (
        mujoco.mjtCamera.mjCAMERA_FREE, (0.3, 0.0, 1.45), 4.6, -150.0, -18.0)
    backend.renderer.frame_billboard(d)
    renderer.update_scene(d, cam)
    for tilt in TILTS:  # the orbit's grid waypoints, drawn as small markers
        for pan in PANS:
            if renderer.scene.ngeom >= renderer.scene.maxgeom:
                break
            g = renderer.scene.geoms[renderer.scene.ngeom]
            mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([0.015, 0, 0]),
                                pose_to_position(tilt, pan, backend.params.radius), np.eye(3).ravel(),
                                np.array([1.0, 0.8, 0.1, 0.9], np.float32))
            renderer.scene.ngeom += 1
    cv2.imwrite(str(path), renderer.render()[:, :, ::-1])
    renderer.close()


def drone_camera_png(env: FrontalShotEnv, path: Path) -> None:
    """One row: the 64x64 observations (shown 4x) along a short flight, with the pose under each."""
    obs, info = env.reset(options={"series": 0, "tilt": 30, "pan": -45})
    tiles = []
    for action in (None, 4, 4, 1, 4, 1):
        if action is not None:
            obs, _, _, _, info = env.step(action)
        tile = cv2.resize(obs, (256, 256), interpolation=cv2.INTER_NEAREST)
        tile = np.concatenate([tile, np.full((34, 256, 3), 255, np.uint8)])
        cv2.putText(tile, f"tilt {info['tilt']:+.0f}  pan {info['pan']:+.0f}", (12, 282), cv2.FONT_HERSHEY_SIMPLEX,
                    0.7, (0, 0, 0), 1, cv2.LINE_AA)
        tiles.append(tile)
    cv2.imwrite(str(path), np.concatenate(tiles, axis=1)[:, :, ::-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hpid", default=None, help="the HPID folder (default $MJFRONTAL_HPID)")
    args = parser.parse_args()
    faces = load_faces(hpid=args.hpid, progress=False)
    env = FrontalShotEnv(faces=faces, backend="mujoco")
    drone_camera_png(env, OUT / "drone_camera.png")
    env.reset(options={"series": 0, "tilt": -15, "pan": -30})
    env.step(4)
    scene_png(env, OUT / "scene.png")
    env.close()
    print(f"wrote {OUT / 'scene.png'} and {OUT / 'drone_camera.png'}")


if __name__ == "__main__":
    main()
