"""Flight: every grid move settles on the sphere; rates stay in bounds; determinism; the controller's mixer."""
import itertools
import math

import numpy as np
import pytest

from mjfrontal.sim import MujocoBackend, SimParams
from mjfrontal.sim.controller import ThrustMixer
from mjfrontal.sim.orbit import PANS, TILTS, pose_to_position

SPHERE_TOL = 0.03  # m: "never leaves the sphere by more than a few cm"


@pytest.fixture(scope="module")
def backend():
    faces = np.random.default_rng(1).integers(0, 256, (1, 7, 13, 64, 64, 3), dtype=np.uint8)
    b = MujocoBackend(faces)
    yield b
    b.close()


def grid_moves():
    for ti, pi in itertools.product(range(len(TILTS)), range(len(PANS))):
        for dt, dp in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            if 0 <= ti + dt < len(TILTS) and 0 <= pi + dp < len(PANS):
                yield (TILTS[ti], PANS[pi]), (TILTS[ti + dt], PANS[pi + dp])


def assert_clean(metrics, b):
    assert metrics["warnings"] == 0 and not metrics["collided"]
    assert metrics["max_sphere_dev"] < SPHERE_TOL
    assert np.all(np.isfinite(b.data.qpos)) and np.all(np.isfinite(b.data.qvel))
    assert int(b.data.warning.number.sum()) == 0


def assert_settled_at(b, tilt, pan, metrics):
    p = b.params
    assert metrics["settled"]
    assert metrics["settle_time"] < p.move_time_cap
    assert np.linalg.norm(b.data.qpos[:3] - pose_to_position(tilt, pan, p.radius)) < p.settle_pos_tol
    assert np.linalg.norm(b.data.qvel[:3]) < p.settle_vel_tol
    assert b.pose() == (pytest.approx(tilt, abs=0.5), pytest.approx(pan, abs=0.5))


def test_reset_hovers_at_rest_on_the_sphere(backend):
    for tilt, pan in [(0, 0), (-60, -90), (60, 90), (15, -45)]:
        backend.reset(0, tilt, pan)
        assert backend.pose() == (pytest.approx(tilt), pytest.approx(pan))
        assert np.all(backend.data.qvel == 0)
        m = backend.move_to(tilt, pan)  # already there: nothing to fly
        assert m["settled"] and m["settle_time"] == 0.0
        # Hovering holds the pose: the reset thrusts balance gravity.
        m = backend.fly_rates(0.0, 0.0, 1.0)
        assert m["settled"] and m["max_sphere_dev"] < 1e-6


def test_every_single_grid_move_settles_on_the_sphere(backend):
    times = []
    for (t0, p0), (t1, p1) in grid_moves():
        backend.reset(0, t0, p0)
        m = backend.move_to(t1, p1)
        assert_clean(m, backend)
        assert_settled_at(backend, t1, p1, m)
        assert m["max_track_err"] < SPHERE_TOL
        assert 0 < m["mean_thrust"] <= m["max_thrust"] <= 4 * 2.5 * 1.2 * 9.81 / 4 + 1e-9
        assert m["impulse"] == pytest.approx(m["mean_thrust"] * m["sim_time"])
        times.append(m["settle_time"])
    assert len(times) == 4 * 7 * 13 - 2 * 7 - 2 * 13
    assert max(times) < 1.5


def test_a_long_random_walk_stays_on_the_sphere(backend):
    """Chained moves start from the previous move's settled state, not from rest."""
    rng = np.random.default_rng(7)
    ti, pi = 3, 6
    backend.reset(0, 0, 0)
    for _ in range(300):
        dt, dp = ((1, 0), (-1, 0), (0, 1), (0, -1))[rng.integers(4)]
        ti, pi = min(6, max(0, ti + dt)), min(12, max(0, pi + dp))  # the env's business: clamp at the edge
        m = backend.move_to(TILTS[ti], PANS[pi])
        assert_clean(m, backend)
        assert_settled_at(backend, TILTS[ti], PANS[pi], m)


def test_long_moves_across_the_sphere():
    faces = np.zeros((1, 7, 13, 64, 64, 3), np.uint8)
    with MujocoBackend(faces, SimParams(move_time_cap=8.0)) as b:  # corner to corner takes ~5 s
        for start, target in [((-60, -90), (60, 90)), ((60, -90), (-60, 90)), ((0, -90), (0, 90)),
                              ((-60, 0), (60, 0))]:
            b.reset(0, *start)
            m = b.move_to(*target)
            assert_clean(m, b)
            assert_settled_at(b, *target, m)


def test_the_time_cap_ends_a_move(backend):
    backend.reset(0, -60, -90)
    m = backend.move_to(60, 90)
    assert not m["settled"] and m["sim_time"] == pytest.approx(backend.params.move_time_cap)
    assert_clean(m, backend)


def test_move_to_rejects_poses_off_the_bounds(backend):
    backend.reset(0, 0, 0)
    for bad in [(61, 0), (0, -91), (math.nan, 0)]:
        with pytest.raises(ValueError, match="move_to"):
            backend.move_to(*bad)


def test_fly_rates_stays_within_the_bounds(backend):
    lo_t, hi_t, lo_p, hi_p = -60, 60, -90, 90
    backend.reset(0, 0, 0)
    for tilt_rate, pan_rate in [(-200, 0), (200, 200), (-45, -300), (60, 0), (0, 90), (-60, -60)]:
        m = backend.fly_rates(tilt_rate, pan_rate, 3.0)
        tilt, pan = backend.pose()
        assert lo_t - 0.5 <= tilt <= hi_t + 0.5 and lo_p - 0.5 <= pan <= hi_p + 0.5
        assert_clean(m, backend)
        assert m["max_track_err"] < SPHERE_TOL
        ref = backend.flight.rates
        assert lo_t <= ref.tilt <= hi_t and lo_p <= ref.pan <= hi_p
    m = backend.fly_rates(-60, 0, 4.0)
    assert backend.pose()[0] == pytest.approx(-60, abs=1.0)  # pushed against the top bound, held there
    assert backend.pose()[0] >= -60.5 and m["max_sphere_dev"] < SPHERE_TOL


def test_fly_rates_moves_at_the_commanded_rate(backend):
    backend.reset(0, 0, -90)
    backend.fly_rates(0, 30, 1.0)  # spin-up
    _, pan0 = backend.pose()
    backend.fly_rates(0, 30, 1.0)
    _, pan1 = backend.pose()
    assert pan1 - pan0 == pytest.approx(30, abs=1.5)
    backend.fly_rates(0, 1e6, 0.8)  # clipped to rate_limit, reached smoothly
    rate = backend.flight.rates.pan_axis.rate
    assert backend.params.rate_limit - 1.0 < rate <= backend.params.rate_limit


def test_fly_rates_rejects_non_finite_input(backend):
    for bad in [(math.nan, 0, 1), (0, math.inf, 1), (0, 0, math.nan), (0, 0, 0.0), (0, 0, -1)]:
        with pytest.raises(ValueError, match="fly_rates"):
            backend.fly_rates(*bad)


def run_episode(b):
    out = []
    b.reset(0, 30, -45)
    for target in [(15, -45), (15, -30), (0, -30), (0, -15), (-15, -15)]:
        out.append((b.move_to(*target), b.observation().copy(), b.pose()))
    out.append((b.fly_rates(20.0, -35.0, 0.7), b.observation().copy(), b.pose()))
    return out


def test_determinism_bit_for_bit(backend):
    faces = np.random.default_rng(1).integers(0, 256, (1, 7, 13, 64, 64, 3), dtype=np.uint8)
    with MujocoBackend(faces) as other:
        first, second, third = run_episode(backend), run_episode(other), run_episode(backend)
    for a, b in [(first, second), (first, third)]:
        for (ma, oa, pa), (mb, ob, pb) in zip(a, b, strict=True):
            assert ma == mb  # floats compared exactly
            assert pa == pb
            assert np.array_equal(oa, ob)


def test_mixer_inverts_the_rotor_geometry():
    xy = [(0.159, 0.159), (0.159, -0.159), (-0.159, 0.159), (-0.159, -0.159)]
    k = [-0.016, 0.016, 0.016, -0.016]
    mix = ThrustMixer(xy, k, 7.36)
    f = mix(12.0, 0.1, -0.05, 0.01)
    total = sum(f)
    mx = sum(y * fi for (_, y), fi in zip(xy, f, strict=True))
    my = sum(-x * fi for (x, _), fi in zip(xy, f, strict=True))
    mz = sum(ki * fi for ki, fi in zip(k, f, strict=True))
    assert (total, mx, my, mz) == (pytest.approx(12.0), pytest.approx(0.1), pytest.approx(-0.05),
                                   pytest.approx(0.01))
    # Saturated: thrusts stay in range, roll/pitch keep priority over yaw.
    f = mix(2.0, 0.5, 0.0, 1.0)
    assert all(0.0 <= fi <= 7.36 for fi in f)
    assert sum(y * fi for (_, y), fi in zip(xy, f, strict=True)) == pytest.approx(0.5)
    with pytest.raises(ValueError):
        ThrustMixer([(0.1, 0.1)] * 4, k, 7.36)


def test_params_are_validated():
    with pytest.raises(ValueError, match="timestep"):
        SimParams(timestep=0.003)  # does not divide the 10 ms control period
    with pytest.raises(ValueError, match="radius"):
        SimParams(radius=-1.0)
    assert SimParams().substeps == 1 and SimParams(timestep=0.005).substeps == 2
    assert SimParams().control_dt == pytest.approx(0.01)
