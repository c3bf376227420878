"""Simulation layer: a MuJoCo quadrotor orbiting a face billboard, its controller, flight and rendering.

The OpenGL defaults ($MUJOCO_GL=egl, $LP_NUM_THREADS=0) are set by the package's ``__init__``.
"""

from .backend import MujocoBackend
from .orbit import PANS, TILTS, nearest_grid_index, pose_to_position, position_to_pose
from .params import ControllerGains, SimParams

__all__ = ["MujocoBackend", "SimParams", "ControllerGains", "TILTS", "PANS", "pose_to_position",
           "position_to_pose", "nearest_grid_index"]
