"""Observation backends: what the drone camera sees at a pose.

``lookup`` replays the face images directly (the paper's own simulator). ``mujoco`` flies a simulated
quadrotor and renders its gimbal camera (``mjfrontal.sim``). Both speak the same protocol, in degrees.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from ..data import PANS, TILTS, FaceSet
from ..data.grid import PAN_RANGE, TILT_RANGE, nearest_grid_index
from .motion import relative_pose


class Backend(Protocol):
    """What the envs ask of a backend (:mod:`mjfrontal.sim.backend`'s ``MujocoBackend`` documents each call). A
    backend that cannot do one (the lookup backend draws no wide frame) raises ValueError saying so."""

    def reset(self, series: int, tilt: float, pan: float) -> None: ...
    def move_to(self, tilt: float, pan: float) -> dict: ...
    def fly_rates(self, tilt_rate: float, pan_rate: float, duration: float) -> dict: ...
    def set_head(self, tilt: float, pan: float) -> None: ...
    def set_look(self, look) -> None: ...
    def pose(self) -> tuple[float, float]: ...
    def observation(self) -> np.ndarray: ...
    def wide_frame(self, yaw_error: float = 0.0, pitch_error: float = 0.0) -> np.ndarray: ...
    def view(self) -> np.ndarray: ...
    def drawn(self) -> tuple: ...
    def close(self) -> None: ...


class LookupBackend:
    """Image replay: the observation at a pose is the face crop of the grid pose nearest to the pose seen
    (the drone's pose relative to the head, when the head is turned)."""

    def __init__(self, faces: FaceSet):
        self.faces = faces
        self._series, self._tilt, self._pan = 0, 0.0, 0.0
        self._head = (0.0, 0.0)
        self._ti, self._pi = 0, 0

    def reset(self, series: int, tilt: float, pan: float) -> None:
        self._series, self._head = series, (0.0, 0.0)
        self.move_to(tilt, pan)

    def move_to(self, tilt: float, pan: float) -> dict:
        self._tilt, self._pan = tilt, pan
        seen_tilt, seen_pan = relative_pose(tilt, pan, *self._head)
        self._ti, self._pi = nearest_grid_index(seen_tilt, seen_pan)
        return {}

    def set_head(self, tilt: float, pan: float) -> None:
        self._head = (float(tilt), float(pan))
        self.move_to(self._tilt, self._pan)

    def fly_rates(self, tilt_rate: float, pan_rate: float, duration: float) -> dict:
        tilt = min(max(self._tilt + tilt_rate * duration, TILT_RANGE[0]), TILT_RANGE[1])
        pan = min(max(self._pan + pan_rate * duration, PAN_RANGE[0]), PAN_RANGE[1])
        return self.move_to(tilt, pan)

    def pose(self) -> tuple[float, float]:
        return self._tilt, self._pan

    def observation(self) -> np.ndarray:
        return self.faces.grid[self._series, self._ti, self._pi].copy()

    def view(self) -> np.ndarray:
        return np.array(self.faces.view(self._series, TILTS[self._ti], PANS[self._pi]))

    def set_look(self, look) -> None:
        if look is not None:
            raise ValueError("the lookup backend replays a data set's images: it has no render to randomise "
                             "(backend='mujoco' renders the live heads)")

    def wide_frame(self, yaw_error: float = 0.0, pitch_error: float = 0.0) -> np.ndarray:
        raise ValueError("the lookup backend replays a data set's crops: it has no wide camera frame for a "
                         "detector (backend='mujoco' renders one)")

    def drawn(self) -> tuple:
        raise ValueError("the lookup backend replays images: it has no MuJoCo scene to draw (backend='mujoco')")

    def close(self) -> None:
        pass


BACKENDS = ("lookup", "mujoco")


def make_backend(name: str, faces: FaceSet, head_detail: str | None = None) -> Backend:
    if name == "lookup":
        return LookupBackend(faces)
    if name == "mujoco":
        from ..sim.backend import MujocoBackend  # imports MuJoCo's GL only when asked for

        return MujocoBackend(faces.grid, heads=faces.heads, head_detail=head_detail)
    raise ValueError(f"backend must be one of {BACKENDS}, got {name!r}")
