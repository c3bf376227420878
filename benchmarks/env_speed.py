"""Env steps per second on one core, in one run: the lookup backend, the flown + rendered discrete and continuous
envs on the face billboard (the HPID, or the procedural heads' crops without one) and around the live 3D heads,
the authors' simulator restated as a minimal dict-lookup replay env, the flown envs with the face detector in the
loop (crop="detector": the wide frame rendered, dlib's detector, the crop of its box), and the time to build each
flown scene.

    python benchmarks/env_speed.py --hpid ../shared/hpid [--steps 3000] [--detector-steps 200] [--repeats 3]
        [--moves 300] [--python-flight] [--vector-steps 1000]

Each rate is the best of ``--repeats`` runs of the same seeded actions (the least disturbed on a shared CPU);
the flown rows of an action space take turns, one run each per repeat, so that a load weighs on them alike.
The live envs first show every series of their pool once, so that the rates are the steady state: a series'
head is compiled when first shown, which the "first frame of a new series" row times. The live heads are drawn
at the default level of detail (the v1 ids), and in full (``head_detail="full"``, the v0 ids) beside them.

The vector rows run each env in Gymnasium's async vector env (``gym.make_vec(..., vectorization_mode="async")``,
forked workers, each making its own GL contexts), one env per core of the process' affinity at start, with
Gymnasium's worker and with mjfrontal's polling worker (``mjfrontal.envs.vector.polling_worker``), against one
env on one core, the three taking turns; the load average before them is printed (on a shared machine the
ratio is what another job leaves of the second core).

The physics-limit row of each action space is what MuJoCo itself allows: the physics steps that each of the
billboard env's steps took, run bare from the same state with one ``mujoco.mj_step(m, d, nstep)`` call, plus a
billboard frame; every flown env is shown against it. The flight rows time single grid moves (``Flight.move_to``,
``--moves`` of a random walk, each the best of ``--repeats`` runs from the same state) against the same physics
steps run bare: the compiled flight (``mjfrontal/sim/flight.c``) and its Python reference. ``--python-flight``
adds the flown envs with the Python flight (the speed before the compiled one). The GL renderer and vendor of
the context the frames were drawn in are printed first ($MUJOCO_GL; on a GPU, MUJOCO_GL=egl and
$MUJOCO_EGL_DEVICE_ID pick the card).
"""
import argparse
import dataclasses
import os
import time
from functools import partial

import gymnasium as gym
import mujoco
import numpy as np
import torch

from mjfrontal.data import load_faces
from mjfrontal.data.synthetic.mjcf import _CENTRES
from mjfrontal.envs import FrontalShotContinuousEnv, FrontalShotEnv
from mjfrontal.envs.vector import polling_worker
from mjfrontal.evaluation.reference_replay import ReplayEnv
from mjfrontal.sim import MujocoBackend, SimParams
from mjfrontal.sim.orbit import PANS, TILTS

STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def rate(step, actions) -> float:
    t = time.perf_counter()
    for a in actions:
        step(a)
    return len(actions) / (time.perf_counter() - t)


class EnvRun:
    """One env and its actions; each call is one timed run from the same seed (steps/s)."""

    def __init__(self, make, actions, native: bool = True):
        self.env, self.actions = make(), actions
        if not native:
            self.env.unwrapped.backend.flight.native = False  # the Python reference flight
        for s in self.env.series_pool if self.env.faces.heads is not None else ():
            self.env.reset(options={"series": s})  # compile every head of the pool before the clock runs

    def _step(self, a):
        if self.env.step(a)[3]:
            self.env.reset()

    def __call__(self) -> float:
        self.env.reset(seed=0)
        return rate(self._step, self.actions)

    def close(self):
        self.env.close()


class VectorRun:
    """``n`` envs of ``env_id`` in Gymnasium's async vector env (forked workers, each free to run on ``cores``);
    each call is one timed run of the actions from the same seeds (env steps/s, the ``n`` envs together)."""

    def __init__(self, env_id: str, kwargs: dict, actions, n: int, cores: set, worker=None):
        parent = os.sched_getaffinity(0)
        os.sched_setaffinity(0, cores)  # the workers inherit it; the parent only waits on their pipes
        try:
            self.env = gym.make_vec(env_id, num_envs=n, vectorization_mode="async",
                                    vector_kwargs={"worker": worker} if worker else None, **kwargs)
        finally:
            os.sched_setaffinity(0, parent)
        self.n, self.actions = n, [np.stack([actions[t], actions[-1 - t]][:n]) for t in range(len(actions))]
        for s in self.env.get_attr("series_pool")[0]:  # compile every head of the pool before the clock runs
            self.env.reset(options={"series": s})

    def __call__(self) -> float:
        self.env.reset(seed=0)
        return self.n * rate(self.env.step, self.actions)

    def close(self):
        self.env.close()


class PhysicsLimit:
    """The physics steps of each of an env's steps run bare from the state the env started it in, with one
    ``mj_step(m, d, nstep)`` call, plus a billboard frame; each call is one timed run (steps/s)."""

    def __init__(self, make, actions):
        self.env = make()
        backend = self.env.unwrapped.backend
        m, d = backend.scene.model, backend.data
        self.env.reset(seed=0)
        self.steps = []
        for a in actions:
            state = np.empty(mujoco.mj_stateSize(m, STATE))
            mujoco.mj_getState(m, d, state, STATE)
            _, _, _, truncated, info = self.env.step(a)
            self.steps.append((state, round(info["flight"]["sim_time"] / m.opt.timestep)))
            if truncated:
                self.env.reset()

    def __call__(self) -> float:
        backend = self.env.unwrapped.backend
        m, d = backend.scene.model, backend.data
        spent = 0.0
        for state, n in self.steps:
            mujoco.mj_setState(m, d, state, STATE)
            t = time.perf_counter()
            mujoco.mj_step(m, d, n)
            backend.observation()
            spent += time.perf_counter() - t
        return len(self.steps) / spent

    def close(self):
        self.env.close()


def best_rates(runs: dict, repeats: int) -> dict:
    """The best of ``repeats`` calls of each run, the runs taking turns (each repeat runs every one of them once),
    so that the machine's load weighs on each row alike."""
    best = dict.fromkeys(runs, 0.0)
    try:
        for _ in range(repeats):
            for name, run in runs.items():
                best[name] = max(best[name], run())
    finally:
        for run in runs.values():
            run.close()
    return best


def env_rate(make, actions, repeats: int) -> float:
    return best_rates({"env": EnvRun(make, actions)}, repeats)["env"]


def gl_device(backend) -> str:
    """GL_RENDERER and GL_VENDOR of the context the billboard frames are drawn in."""
    try:
        backend.observation()  # makes the renderer's context
        backend.renderer._billboard.obs._gl_context.make_current()
        from OpenGL import GL
        names = (GL.glGetString(GL.GL_RENDERER), GL.glGetString(GL.GL_VENDOR), GL.glGetString(GL.GL_VERSION))
        what = "; ".join(n.decode() for n in names)
    except Exception as e:  # noqa: BLE001 - a benchmark prints what it can
        what = f"unknown ({e})"
    device = os.environ.get("MUJOCO_EGL_DEVICE_ID")
    return (f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}" + (f", MUJOCO_EGL_DEVICE_ID={device}" if device else "")
            + f": {what}")


def flight_times(faces, moves: int, repeats: int) -> dict:
    """Seconds of ``moves`` grid moves of a random walk, each the best of ``repeats`` runs from its start state:
    compiled, Python, and their physics steps run bare; and the physics steps flown."""
    backend = MujocoBackend(faces.grid)
    flight, m, d = backend.flight, backend.scene.model, backend.data
    rng = np.random.default_rng(0)
    ti, pi = 3, 6
    backend.reset(0, TILTS[ti], PANS[pi])
    total = {"compiled": 0.0, "python": 0.0, "bare": 0.0, "physics steps": 0}
    start, end = np.empty(mujoco.mj_stateSize(m, STATE)), np.empty(mujoco.mj_stateSize(m, STATE))
    for _ in range(moves):
        dt, dp = ((1, 0), (-1, 0), (0, 1), (0, -1))[rng.integers(4)]
        ti, pi = min(6, max(0, ti + dt)), min(12, max(0, pi + dp))
        mujoco.mj_getState(m, d, start, STATE)
        rate_ff = flight.controller._rate_ff
        best = {}
        for name in ("python", "compiled"):  # compiled last: the walk goes on from its end state
            flight.native = name == "compiled"
            for _ in range(repeats):
                mujoco.mj_setState(m, d, start, STATE)
                flight.controller._rate_ff = rate_ff
                t = time.perf_counter()
                metrics = backend.move_to(TILTS[ti], PANS[pi])
                best[name] = min(best.get(name, float("inf")), time.perf_counter() - t)
        mujoco.mj_getState(m, d, end, STATE)
        rate_ff, n = flight.controller._rate_ff, round(metrics["sim_time"] / m.opt.timestep)
        for _ in range(repeats):
            mujoco.mj_setState(m, d, start, STATE)
            t = time.perf_counter()
            mujoco.mj_step(m, d, n)
            best["bare"] = min(best.get("bare", float("inf")), time.perf_counter() - t)
        mujoco.mj_setState(m, d, end, STATE)
        flight.controller._rate_ff = rate_ff
        for name, seconds in best.items():
            total[name] += seconds
        total["physics steps"] += n
    backend.close()
    return total


def build_times(faces, repeats: int, series: int = 5) -> tuple[float, float]:
    """Seconds from the faces to the first observation, and to the first observation of another series (best of
    ``repeats``; the face-box centres are read from the cache each time, as a fresh process reads them)."""
    build = switch = float("inf")
    for _ in range(repeats):
        _CENTRES.clear()
        t = time.perf_counter()
        backend = MujocoBackend(faces.grid, heads=faces.heads)
        backend.observation()
        t1 = time.perf_counter()
        backend.reset(series, 0.0, 0.0)
        backend.observation()
        build, switch = min(build, t1 - t), min(switch, time.perf_counter() - t1)
        backend.close()
    return build, switch


def vector_rows(envs: dict, billboard, live, steps: int, cores: set, repeats: int) -> None:
    """1 env on one core against ``len(cores)`` envs of Gymnasium's async vector env, with Gymnasium's worker and
    with mjfrontal's polling worker (``mjfrontal.envs.vector``), taking turns."""
    if not steps or len(cores) < 2:
        return
    ids = {"discrete": "mjfrontal/FrontalShot-v1", "continuous": "mjfrontal/FrontalShotContinuous-v1"}
    n = len(cores)
    print(f"\nvector envs: Gymnasium's async vector env (forked workers) of {n} envs on cores {sorted(cores)} "
          f"against 1 env on one core, {steps} steps per env; load average before "
          f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(f"{'env':46s} {'1 env':>10s} {f'{n} async envs':>14s} {'ratio':>7s} {'polling worker':>15s} {'ratio':>7s}")
    for space, (cls, actions) in envs.items():
        for what, f in (("billboard", billboard), ("live heads", live)):
            kwargs = {"faces": f, "backend": "mujoco"}
            best = best_rates({"1": EnvRun(partial(cls, **kwargs), actions[:steps]),
                               "n": VectorRun(ids[space], kwargs, actions[:steps], n, cores),
                               "poll": VectorRun(ids[space], kwargs, actions[:steps], n, cores, polling_worker)},
                              repeats)
            print(f"{space + ', ' + what:46s} {best['1']:10,.1f} {best['n']:14,.1f} {best['n'] / best['1']:6.2f}x "
                  f"{best['poll']:15,.1f} {best['poll'] / best['1']:6.2f}x")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--hpid", default=None, help="the HPID folder (default $MJFRONTAL_HPID)")
    parser.add_argument("--steps", type=int, default=3000, help="steps per env (the lookup ones run 10x more)")
    parser.add_argument("--detector-steps", type=int, default=200, help="steps per env with the detector in the "
                                                                         "loop (about 100x slower); 0: no such rows")
    parser.add_argument("--repeats", type=int, default=3, help="runs per row; the best is printed")
    parser.add_argument("--moves", type=int, default=300, help="grid moves of the flight rows")
    parser.add_argument("--python-flight", action="store_true", help="also the flown envs with the Python flight")
    parser.add_argument("--vector-only", action="store_true", help="only the vector env rows (on idle cores)")
    parser.add_argument("--vector-steps", type=int, default=1000, help="steps per env of the vector env rows "
                                                                       "(1 env against 2 async envs); 0: none")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cores = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(cores)})  # one core, as "per core" says
    faces = load_faces(hpid=args.hpid, progress=False)
    live = load_faces(dataset="synthetic", progress=False)
    billboard = faces if faces.heads is None else dataclasses.replace(faces, heads=None)
    rng = np.random.default_rng(0)
    discrete = rng.integers(0, 5, 10 * args.steps).tolist()
    continuous = list(rng.uniform(-1, 1, (args.steps, 2)).astype(np.float32))
    n, k, nd = args.steps, args.repeats, args.detector_steps

    with MujocoBackend(billboard.grid) as backend:
        print(f"rendered with {gl_device(backend)}")
    print(f"billboard: {billboard.source}; live heads: {live.source}")
    envs = {"discrete": (FrontalShotEnv, discrete[:n]), "continuous": (FrontalShotContinuousEnv, continuous)}
    if args.vector_only:
        vector_rows(envs, billboard, live, args.vector_steps, cores, k)
        return
    replay = ReplayEnv(billboard, 0, 20, seed=0)
    replay.reset()
    rows = {"minimal replay (authors' simulator)": max(rate(replay.step, discrete) for _ in range(k)),
            "discrete, lookup backend": env_rate(lambda: FrontalShotEnv(faces=billboard, backend="lookup"),
                                                 discrete, k)}
    for space, (cls, actions) in envs.items():  # each space's flown rows take turns (best_rates)
        runs = {f"{space}, physics limit": PhysicsLimit(partial(cls, faces=billboard, backend="mujoco"), actions)}
        for what, f in (("billboard", billboard), ("live heads", live)):
            runs[f"{space}, {what} (mujoco)"] = EnvRun(partial(cls, faces=f, backend="mujoco"), actions)
            if f is live:  # the v0 ids' live heads: the full mesh
                runs[f"{space}, live heads (mujoco), full detail (v0)"] = EnvRun(
                    partial(cls, faces=f, backend="mujoco", head_detail="full"), actions)
            if args.python_flight:
                runs[f"{space}, {what} (mujoco), Python flight"] = EnvRun(partial(cls, faces=f, backend="mujoco"),
                                                                          actions, native=False)
        rows.update(best_rates(runs, k))
    for space, (cls, actions) in envs.items() if nd else ():
        for what, f in (("billboard", billboard), ("live heads", live)):
            rows[f"{space}, {what}, detector"] = env_rate(partial(cls, faces=f, backend="mujoco", crop="detector"),
                                                          actions[:nd], k)
    base = rows["minimal replay (authors' simulator)"]
    print(f"{'env':46s} {'steps/s/core':>13s} {'vs replay':>10s} {'vs billboard':>13s} {'vs physics':>11s} "
          f"{'vs compiled':>12s} {'vs annotated':>13s}")
    for name, r in rows.items():
        board = (rows.get(name.replace("live heads", "billboard").replace(", full detail (v0)", ""))
                 if "live heads" in name else None)
        annotated = rows.get(name.replace(", detector", " (mujoco)")) if name.endswith("detector") else None
        limit = rows.get(name.split(",")[0] + ", physics limit") if "(mujoco)" in name else None
        compiled = rows.get(name.replace(", Python flight", "")) if name.endswith("Python flight") else None
        cells = [f"{r / board:12.2f}x" if board else "", f"{r / limit:10.2f}x" if limit else "",
                 f"{r / compiled:11.2f}x" if compiled else "", f"{r / annotated:12.3f}x" if annotated else ""]
        print(f"{name:46s} {r:13,.1f} {r / base:9.2f}x {cells[0]:>13s} {cells[1]:>11s} {cells[2]:>12s} "
              f"{cells[3]:>13s}")
    vector_rows(envs, billboard, live, args.vector_steps, cores, k)
    flights = flight_times(billboard, args.moves, k)
    steps = flights["physics steps"]
    print(f"\nflight: {args.moves} grid moves, {steps} physics steps of {1e3 * SimParams().timestep:g} ms, "
          f"each move the best of {k}")
    for name in ("bare", "compiled", "python"):
        label = {"bare": "physics steps run bare (mj_step)", "compiled": "move_to, compiled flight",
                 "python": "move_to, Python flight"}[name]
        seconds = flights[name]
        print(f"{label:46s} {1e6 * seconds / args.moves:9.1f} us/move {1e6 * seconds / steps:7.2f} us/step "
              f"{seconds / flights['bare']:7.2f}x bare")
    board_build, _ = build_times(billboard, k)
    live_build, live_switch = build_times(live, k)
    for name, seconds in (("scene build to first frame, billboard", board_build),
                          ("scene build to first frame, live heads", live_build),
                          ("first frame of a new series, live heads", live_switch)):
        print(f"{name:46s} {seconds:12.3f} s")


if __name__ == "__main__":
    main()
