"""Simulation layer: a MuJoCo quadrotor orbiting a face billboard, its controller, flight and rendering.

The OpenGL backend defaults to EGL (headless) unless $MUJOCO_GL says otherwise, and Mesa's software
rasteriser (llvmpipe) to rendering on the calling thread unless $LP_NUM_THREADS says otherwise: for 64 x 64
frames its worker threads cost more than they save (0.07 ms a frame instead of 0.2 ms on 2 cores). Both only
take effect if mujoco / OpenGL have not been loaded yet.
"""
import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "0")

from .backend import MujocoBackend  # noqa: E402
from .orbit import PANS, TILTS, nearest_grid_index, pose_to_position, position_to_pose  # noqa: E402
from .params import ControllerGains, SimParams  # noqa: E402

__all__ = ["MujocoBackend", "SimParams", "ControllerGains", "TILTS", "PANS", "pose_to_position",
           "position_to_pose", "nearest_grid_index"]
