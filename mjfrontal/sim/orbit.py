"""The orbit sphere around the head and the relative pose (tilt, pan) of a point on it, in degrees.

Conventions (the envs rely on them): the face looks along +x of the head frame (the world frame turned by the
head's yaw about z). ``tilt`` is minus the drone's elevation above the head's horizontal plane (flying up
lowers the tilt: the paper's "up" action); ``pan`` is the drone's azimuth about the head's vertical axis,
positive towards the drone's own right when it faces the head (flying to its left lowers the pan).
"""
from __future__ import annotations

import math

import numpy as np

# The grid and its nearest-cell lookup live in data/grid.py (one definition for every layer); re-exported here.
from ..data.grid import PAN_RANGE, PANS, TILT_RANGE, TILTS, nearest_grid_index

__all__ = ["TILTS", "PANS", "TILT_RANGE", "PAN_RANGE", "HEAD_POS", "direction", "pose_to_position",
           "pose_to_point", "position_to_pose", "nearest_grid_index", "check_pose"]

# The flight bounds are the grid's TILT_RANGE and PAN_RANGE.
HEAD_POS: tuple[float, float, float] = (0.0, 0.0, 1.7)  # the head centre, the orbit's (m); SimParams.head_pos


def direction(tilt: float, pan: float) -> tuple[float, float, float]:
    """Unit vector from the head centre to the pose, in the head frame."""
    e, p = math.radians(-tilt), math.radians(pan)
    return (math.cos(e) * math.cos(p), math.cos(e) * math.sin(p), math.sin(e))


def pose_to_position(tilt: float, pan: float, radius: float, *, center=HEAD_POS, head_yaw: float = 0.0) -> np.ndarray:
    """World position of the point at ``radius`` from the head centre seen at (tilt, pan) (degrees)."""
    return np.array(pose_to_point(tilt, pan, radius, center=center, head_yaw=head_yaw))


def pose_to_point(tilt: float, pan: float, radius: float, *, center=HEAD_POS,
                  head_yaw: float = 0.0) -> tuple[float, float, float]:
    """:func:`pose_to_position` as a tuple of floats (no array: the flight's per-move arithmetic)."""
    x, y, z = direction(tilt, pan)
    c, s = math.cos(math.radians(head_yaw)), math.sin(math.radians(head_yaw))
    return (center[0] + radius * (c * x - s * y), center[1] + radius * (s * x + c * y), center[2] + radius * z)


def position_to_pose(p, *, center=HEAD_POS, head_yaw: float = 0.0) -> tuple[float, float]:
    """(tilt, pan) in degrees of the world point ``p`` relative to the head (the inverse of pose_to_position)."""
    dx, dy, dz = float(p[0]) - center[0], float(p[1]) - center[1], float(p[2]) - center[2]
    c, s = math.cos(math.radians(head_yaw)), math.sin(math.radians(head_yaw))
    x, y = c * dx + s * dy, -s * dx + c * dy
    if x == 0.0 and y == 0.0 and dz == 0.0:
        raise ValueError("position_to_pose: the point is the head centre, its pose is undefined")
    return -math.degrees(math.atan2(dz, math.hypot(x, y))), math.degrees(math.atan2(y, x))


def check_pose(tilt, pan, what: str = "pose") -> tuple[float, float]:
    """Validate a (tilt, pan) target against the flight bounds; returns it as floats."""
    tilt, pan = float(tilt), float(pan)
    if not (math.isfinite(tilt) and math.isfinite(pan)):
        raise ValueError(f"{what}: tilt and pan must be finite, got ({tilt}, {pan})")
    if not (TILT_RANGE[0] <= tilt <= TILT_RANGE[1] and PAN_RANGE[0] <= pan <= PAN_RANGE[1]):
        raise ValueError(f"{what}: (tilt, pan) = ({tilt}, {pan}) is outside tilt {list(TILT_RANGE)}, "
                         f"pan {list(PAN_RANGE)} (degrees)")
    return tilt, pan
