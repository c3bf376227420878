"""The compiled flight (sim/flight.c) against its Python reference: the same trajectories give the same poses
(to 1e-9) and metrics, in the backend and in the envs; without a C compiler the flight falls back to Python,
saying so once."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjfrontal.envs import FrontalShotContinuousEnv, FrontalShotEnv
from mjfrontal.sim import MujocoBackend, SimParams, native
from mjfrontal.sim.orbit import PANS, TILTS

ROOT = Path(__file__).resolve().parents[1]
TOL = 1e-9

pytestmark = pytest.mark.skipif(not native.available() and os.environ.get("CI") != "true",
                                reason="the compiled flight did not build here (no C compiler?)")


def _faces():
    return np.random.default_rng(1).integers(0, 256, (1, 7, 13, 64, 64, 3), dtype=np.uint8)


def _walk(n, seed):
    rng = np.random.default_rng(seed)
    ti, pi, out = 3, 6, []
    for _ in range(n):
        dt, dp = ((1, 0), (-1, 0), (0, 1), (0, -1))[rng.integers(4)]
        ti, pi = min(6, max(0, ti + dt)), min(12, max(0, pi + dp))
        out.append((TILTS[ti], PANS[pi]))
    return out


def flights(b):
    """Moves (grid steps, a random walk chained from settled states, long and capped moves, a null move) and
    rate commands (into and along the bounds, carried over between calls), each with the state it left."""
    out = []

    def record(metrics):
        c, r = b.flight.controller, b.flight.rates
        out.append((metrics, b.data.qpos.tolist() + b.data.qvel.tolist() + b.data.ctrl.tolist(),
                    [*c._rate_ff, r.tilt, r.pan, r.tilt_axis.rate, r.pan_axis.rate, r.pan_axis.accel]))

    for start in ((0, 0), (-60, -90), (45, 75)):
        b.reset(0, *start)
        record(b.move_to(*start))
        for target in ((15, 0), (60, 90), (-60, -90), (0, 15), (30, -45)):
            record(b.move_to(*target))
    b.reset(0, 0, 0)
    for target in _walk(60, 3):
        record(b.move_to(*target))
    for command in ((20.0, -35.0, 0.7), (-200, 0, 3.0), (200, 200, 3.0), (-45, -300, 2.0), (0, 1e6, 0.8),
                    (0, 0, 1.0), (-60, 0, 4.0)):
        record(b.fly_rates(*command))
    record(b.move_to(15, 30))  # a move from where rates left the drone
    return out


def assert_same(compiled, python):
    assert len(compiled) == len(python)
    for (mc, sc, rc), (mp, sp, rp) in zip(compiled, python, strict=True):
        assert mc.keys() == mp.keys()
        for key in mc:
            if isinstance(mp[key], float):
                assert math.isclose(mc[key], mp[key], rel_tol=TOL, abs_tol=TOL), (key, mc[key], mp[key])
            else:
                assert mc[key] == mp[key], (key, mc, mp)
        assert np.allclose(sc, sp, rtol=0, atol=TOL), np.abs(np.subtract(sc, sp)).max()
        assert np.allclose(rc, rp, rtol=0, atol=TOL)


@pytest.mark.parametrize("params", [SimParams(), SimParams(timestep=0.005, move_time_cap=8.0),
                                    SimParams(head_yaw=30.0, radius=1.6)], ids=["default", "substeps", "yawed"])
def test_compiled_flight_flies_as_the_python_reference(params):
    with MujocoBackend(_faces(), params) as b:
        assert b.flight.native
        compiled = flights(b)
        b.flight.native = False
        python = flights(b)
        b.flight.native = True
        again = flights(b)
    assert_same(compiled, python)
    assert compiled == again  # and bit for bit the same when flown again
    moved = [m for m, _, _ in compiled if m["sim_time"] > 0]
    assert len(moved) > 70 and all(m["warnings"] == 0 and not m["collided"] for m in moved)


def test_switching_mid_episode_keeps_the_flight():
    """The compiled and Python loops share the controller's and the rate reference's state."""
    with MujocoBackend(_faces()) as b:
        runs = []
        for switch in (False, True):
            b.reset(0, 0, 0)
            out = []
            for i, command in enumerate([(30.0, 10.0, 0.5), (-20.0, 40.0, 0.5), (5.0, -60.0, 0.5)] * 2):
                b.flight.native = (i % 2 == 1) if switch else True
                m = b.fly_rates(*command)
                out.append((m, b.data.qpos.tolist()))
                b.flight.native = (i % 2 == 0) if switch else True
                out.append((b.move_to(*_walk(6, i)[-1]), b.data.qpos.tolist()))
            runs.append(out)
    for (ma, qa), (mb, qb) in zip(*runs, strict=True):
        assert np.allclose(qa, qb, rtol=0, atol=TOL)
        assert ma["settled"] == mb["settled"] and ma["sim_time"] == mb["sim_time"]


@pytest.mark.parametrize("env_cls", [FrontalShotEnv, FrontalShotContinuousEnv])
def test_the_envs_see_the_same_episodes(billboard_faces, env_cls):
    def run(compiled):
        env = env_cls(faces=billboard_faces, backend="mujoco")
        env.unwrapped.backend.flight.native = compiled
        env.action_space.seed(5)
        obs, _ = env.reset(seed=5)
        out = [obs]
        for _ in range(80):
            obs, reward, _, truncated, info = env.step(env.action_space.sample())
            out.append((obs, reward, info["tilt"], info["pan"], info["flight"]))
            if truncated:
                out.append(env.reset()[0])
        env.close()
        return out

    compiled, python = run(True), run(False)
    for a, b in zip(compiled, python, strict=True):
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b)
            continue
        assert np.array_equal(a[0], b[0]) and a[1] == b[1]
        assert abs(a[2] - b[2]) < TOL and abs(a[3] - b[3]) < TOL
        assert_same([(a[4], [], [])], [(b[4], [], [])])


NO_COMPILER = """
import json, sys, warnings
import numpy as np
from mjfrontal.sim import MujocoBackend, native
faces = np.random.default_rng(1).integers(0, 256, (1, 7, 13, 64, 64, 3), dtype=np.uint8)
out = []
for _ in range(2):  # the fallback is said once per process
    with MujocoBackend(faces) as b:
        assert not b.flight.native
        b.reset(0, 0, 0)
        out.append([b.move_to(15, 15), b.fly_rates(-30.0, 20.0, 0.6), b.data.qpos.tolist()])
try:
    MujocoBackend(faces).flight.native = True
except native.FlightBuildError as e:
    print("required:", e, file=sys.stderr)
else:
    raise AssertionError("native=True without a compiler")
print(json.dumps(out))
"""


@pytest.mark.parametrize("how", ["CC", "PATH"])
def test_without_a_compiler_the_python_flight_flies(tmp_path, how):
    env = {**os.environ, "MJFRONTAL_CACHE": str(tmp_path / "cache"), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    if how == "CC":
        env["CC"] = str(tmp_path / "no-such-compiler")
    else:  # no $CC and nothing on $PATH
        env.pop("CC", None)
        (tmp_path / "bin").mkdir()
        env["PATH"] = str(tmp_path / "bin")
    result = subprocess.run([sys.executable, "-c", NO_COMPILER], env=env, cwd=ROOT, capture_output=True,
                            text=True, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    said = [line for line in result.stderr.splitlines() if "the compiled flight did not build" in line]
    assert len(said) == 1, result.stderr
    assert ("no-such-compiler" if how == "CC" else "no C compiler found") in said[0]
    assert "flying with the Python controller" in said[0]
    assert "required:" in result.stderr
    assert not (tmp_path / "cache" / "kernels").exists() or not any((tmp_path / "cache" / "kernels").glob("flight-*"))
    first, second = json.loads(result.stdout)
    assert first == second
    with MujocoBackend(_faces()) as b:
        b.flight.native = False
        b.reset(0, 0, 0)
        here = [b.move_to(15, 15), b.fly_rates(-30.0, 20.0, 0.6), b.data.qpos.tolist()]
    assert json.loads(json.dumps(here)) == first
