"""One pose grid and one nearest-cell rule for every layer: the lookup and mujoco backends agree on a cell boundary."""
from itertools import pairwise

import numpy as np
import pytest

from mjfrontal.data import grid
from mjfrontal.data.grid import PANS, TIE_TOL, TILTS, nearest_grid_index
from mjfrontal.envs.continuous import FrontalShotContinuousEnv
from mjfrontal.sim import orbit


def _boundaries(values):
    return [((a + b) / 2, i) for i, (a, b) in enumerate(pairwise(values))]


def test_one_grid_definition():
    assert orbit.TILTS is grid.TILTS and orbit.PANS is grid.PANS
    assert orbit.nearest_grid_index is grid.nearest_grid_index
    assert orbit.TILT_RANGE is grid.TILT_RANGE and orbit.PAN_RANGE is grid.PAN_RANGE


@pytest.mark.parametrize("axis", ["tilt", "pan"])
def test_tie_goes_to_the_lower_value_on_both_sides_of_every_boundary(axis):
    values = TILTS if axis == "tilt" else PANS
    for cut, lower in _boundaries(values):
        def index(x):
            ti, pi = nearest_grid_index(x, 0.0) if axis == "tilt" else nearest_grid_index(0.0, x)
            return ti if axis == "tilt" else pi

        assert index(cut) == lower, (axis, cut)
        # MuJoCo's measured pose misses the boundary by ulps, on either side: still the boundary
        assert index(np.nextafter(cut, np.inf)) == lower and index(np.nextafter(cut, -np.inf)) == lower
        assert index(cut + TIE_TOL / 2) == lower and index(cut - TIE_TOL / 2) == lower
        # clearly off the boundary: the nearer value
        assert index(cut + 1e-6) == lower + 1 and index(cut - 1e-6) == lower
    assert nearest_grid_index(-1e3, 1e3) == (0, len(PANS) - 1)  # off the grid: clamps to its edge


# Every boundary of pan at tilt 0 and of tilt at pan 0, and a few corners where both are on a boundary.
BOUNDARY_POSES = ([(0.0, c) for c, _ in _boundaries(PANS)] + [(c, 0.0) for c, _ in _boundaries(TILTS)]
                  + [(7.5, 7.5), (-7.5, -7.5), (22.5, 52.5), (-45.0, -82.5), (45.0, 82.5)])


def test_continuous_env_on_a_cell_boundary_same_image_on_both_backends(billboard_faces):
    envs = {b: FrontalShotContinuousEnv(faces=billboard_faces, backend=b) for b in ("lookup", "mujoco")}
    try:
        for series in (0, 1):
            for tilt, pan in BOUNDARY_POSES:
                obs = {}
                for b, env in envs.items():
                    obs[b], _ = env.reset(seed=0, options={"series": series, "tilt": tilt, "pan": pan})
                ti, pi = nearest_grid_index(tilt, pan)
                expected = billboard_faces.grid[series, ti, pi]
                assert np.array_equal(obs["lookup"], expected), (series, tilt, pan)
                assert np.array_equal(obs["mujoco"], expected), (series, tilt, pan, envs["mujoco"].backend.pose())
    finally:
        for env in envs.values():
            env.close()
