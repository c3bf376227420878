"""MujocoBackend: the envs' observation backend, flown and rendered with MuJoCo (degrees everywhere)."""
from __future__ import annotations

import mujoco
import numpy as np

from .flight import Flight
from .params import SimParams
from .renderer import FaceRenderer
from .scene import build_scene
from .wide import WideCamera, WideParams


class MujocoBackend:
    """A quadrotor orbiting the head at ``params.radius``, its gimbal camera showing the face billboard.

    Args:
        faces: uint8 RGB array (n_series, 7, 13, 64, 64, 3): series, tilt index, pan index (TILTS, PANS).
        params: SimParams (defaults: the documented nominal setup).
        heads: one procedural ``HeadParams`` per series to fly around live 3D heads (seen at the exact
            continuous pose) instead of the billboard of face images.
        head_detail: the procedural heads' level of detail (a key of
            :data:`~mjfrontal.data.head_detail.HEAD_DETAILS`; None: their own, by default ``HEAD_DETAIL``).
        wide: the drone camera's wide frame (``wide_frame``, for a face detector): its size and fixed field of
            view (default ``WideParams()``); its renderer is made on the first wide frame.
    """

    def __init__(self, faces: np.ndarray, params: SimParams | None = None, heads=None,
                 wide: WideParams | None = None, head_detail: str | None = None):
        self.params = params or SimParams()
        if not isinstance(self.params, SimParams):
            raise ValueError(f"params must be a SimParams, got {type(self.params).__name__}")
        self.scene = build_scene(faces, self.params, heads=heads, head_detail=head_detail)
        self.data = mujoco.MjData(self.scene.model)
        self.flight = Flight(self.scene, self.data, self.params)
        self.renderer = FaceRenderer(self.scene, self.params)
        self.wide = WideCamera(self.scene, self.renderer, wide)
        self.reset(0, 0.0, 0.0)

    def reset(self, series: int, tilt: float, pan: float) -> None:
        """Place the drone hovering at rest at (tilt, pan) on the sphere (no flight), the head still (not
        turned), and show ``series``."""
        if not (isinstance(series, (int, np.integer)) and 0 <= series < self.scene.n_series):
            raise ValueError(f"series must be an int in [0, {self.scene.n_series}), got {series!r}")
        self.flight.turn_head(0.0, 0.0)
        self.flight.place(tilt, pan)
        self.renderer.series = int(series)

    def set_look(self, look) -> None:
        """Randomise the live heads' render with a :class:`~mjfrontal.sim.look.Look` (None: the plain render)."""
        self.renderer.set_look(look)

    def move_to(self, tilt: float, pan: float) -> dict:
        """Fly along the sphere to (tilt, pan); returns the flight metrics (see mjfrontal.sim.flight)."""
        return self.flight.move_to(tilt, pan)

    def fly_rates(self, tilt_rate: float, pan_rate: float, duration: float) -> dict:
        """Fly tilt/pan rates (deg/s) for ``duration`` s, kept within the tilt/pan bounds; flight metrics."""
        return self.flight.fly_rates(tilt_rate, pan_rate, duration)

    def set_head(self, tilt: float, pan: float) -> None:
        """Turn the head so that it is seen frontally from orbit pose (tilt, pan): the head frame becomes the
        orbit frame turned by Rz(pan) Ry(tilt) (mjfrontal.envs.motion). The drone does not move."""
        self.flight.turn_head(tilt, pan)

    def pose(self) -> tuple[float, float]:
        """The drone's actual (tilt, pan) on the orbit now (degrees): relative to the head while it is still."""
        return self.flight.pose()

    def observation(self) -> np.ndarray:
        """(64, 64, 3) uint8 RGB frame of the gimbal camera."""
        return self.renderer.observation(self.data)

    def wide_frame(self, yaw_error: float = 0.0, pitch_error: float = 0.0) -> np.ndarray:
        """(height, width, 3) uint8 RGB: the drone camera's wide frame of the whole scene at a fixed field of
        view, aimed at the head centre turned by the aiming errors (deg; see :meth:`WideCamera.aim`)."""
        return self.wide.render(self.data, yaw_error, pitch_error)

    def view(self) -> np.ndarray:
        """Larger RGB uint8 view: the drone camera beside a third-person camera."""
        return self.renderer.view(self.data)

    def drawn(self) -> tuple[mujoco.MjModel, mujoco.MjData, bool]:
        """What a tool that draws the scene itself (a video) must draw now: the model and data the
        observation comes from, and whether that is the flown model with its billboard (live heads are drawn
        from a render model of their own, synced to the flown state)."""
        model, data = self.renderer.drawn(self.data)
        return model, data, model is self.scene.model

    def close(self) -> None:
        self.wide.close()
        self.renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
