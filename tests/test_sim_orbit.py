"""Orbit geometry: pose <-> position, the sign conventions the envs rely on, nearest grid pose."""
import itertools
import math

import numpy as np
import pytest

from mjfrontal.sim.orbit import (
    HEAD_POS,
    PANS,
    TILTS,
    check_pose,
    nearest_grid_index,
    pose_to_position,
    position_to_pose,
)

R = 1.5


def test_grid_matches_the_data_grid():
    from mjfrontal.data.grid import PANS as DATA_PANS
    from mjfrontal.data.grid import TILTS as DATA_TILTS

    assert TILTS == DATA_TILTS == (-60, -30, -15, 0, 15, 30, 60)
    assert PANS == DATA_PANS and len(PANS) == 13 and PANS[0] == -90 and PANS[-1] == 90


@pytest.mark.parametrize("head_yaw", [0.0, 35.0, -120.0])
def test_pose_and_position_are_inverse(head_yaw):
    for tilt, pan in itertools.product(np.linspace(-60, 60, 9), np.linspace(-90, 90, 11)):
        p = pose_to_position(tilt, pan, R, head_yaw=head_yaw)
        assert np.linalg.norm(p - HEAD_POS) == pytest.approx(R)
        t2, p2 = position_to_pose(p, head_yaw=head_yaw)
        assert (t2, p2) == (pytest.approx(tilt, abs=1e-9), pytest.approx(pan, abs=1e-9))


def test_frontal_pose_is_in_front_of_the_face():
    assert pose_to_position(0, 0, R) == pytest.approx(np.array([HEAD_POS[0] + R, HEAD_POS[1], HEAD_POS[2]]))
    # The face looks along the head frame's +x, which turns with the head's yaw.
    p = pose_to_position(0, 0, R, head_yaw=90.0)
    assert p == pytest.approx(np.array([HEAD_POS[0], HEAD_POS[1] + R, HEAD_POS[2]]))


def test_flying_up_lowers_the_tilt():
    above = pose_to_position(-30, 0, R)
    below = pose_to_position(30, 0, R)
    assert above[2] > HEAD_POS[2] > below[2]
    tilt, _ = position_to_pose(np.array(HEAD_POS) + [1.0, 0.0, 0.5])
    assert tilt < 0


def test_pan_is_positive_towards_the_drones_right():
    # The drone at the frontal pose faces the head, i.e. looks along -x; with z up its right is +y.
    forward, up = np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    right = np.cross(forward, up)
    assert right == pytest.approx([0.0, 1.0, 0.0])
    moved_right = pose_to_position(0, 0, R) + 0.1 * right
    _, pan = position_to_pose(moved_right)
    assert pan > 0
    moved_left = pose_to_position(0, 0, R) - 0.1 * right
    assert position_to_pose(moved_left)[1] < 0
    assert pose_to_position(0, 30, R)[1] > 0


def test_position_to_pose_rejects_the_centre():
    with pytest.raises(ValueError, match="head centre"):
        position_to_pose(HEAD_POS)


def test_nearest_grid_index():
    for ti, pi in itertools.product(range(len(TILTS)), range(len(PANS))):
        assert nearest_grid_index(TILTS[ti], PANS[pi]) == (ti, pi)
        assert nearest_grid_index(TILTS[ti] + 0.4, PANS[pi] - 0.4) == (ti, pi)
    assert nearest_grid_index(-100, 200) == (0, len(PANS) - 1)  # off the grid: clamps
    assert nearest_grid_index(44.0, 0) == (TILTS.index(30), PANS.index(0))
    assert nearest_grid_index(46.0, 0) == (TILTS.index(60), PANS.index(0))


def test_check_pose_bounds():
    assert check_pose(60, -90) == (60.0, -90.0)
    for bad in [(61, 0), (0, 90.5), (math.nan, 0), (0, math.inf)]:
        with pytest.raises(ValueError):
            check_pose(*bad)
