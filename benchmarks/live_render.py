"""Where a live-head step's time goes, on one core, in one run: the flight, the observation's render, and what
each cheaper render would cost in pixels. It measures the attempts at the live heads' 1,000 steps/s goal.

    python benchmarks/live_render.py [--frames 300] [--repeats 3]

Rows, each the best of ``--repeats``:
  - flight: ``move_to`` along a random walk of the discrete env's one-cell moves (physics and controller, no render);
  - the observation of a live head as the envs draw it (update_scene + render + read back, 64x64);
  - the same with no light at all, and with no geometry at all (the render's fixed cost);
  - the head's skull rebuilt one and two icosphere subdivisions coarser (a level of detail), with its mean abs
    pixel difference from the frame as shipped over the same poses;
  - the billboard's observation, for comparison.
The poses are the discrete env's grid, each series the same; software rendering (llvmpipe under EGL here)
sets most of the cost, so a GPU's EGL would give other figures.
"""
import argparse
import contextlib
import functools
import os
import time

import numpy as np
import torch

from mjfrontal.data import TILTS, PANS, load_faces
from mjfrontal.data.synthetic import shape
from mjfrontal.sim import MujocoBackend


def best_ms(run, n: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best / n


@contextlib.contextmanager
def skull_subdivisions(n: int):
    """Build skulls from an icosphere of ``n`` subdivisions (the shipped heads use shape.SUBDIVISIONS): the
    skull is the one caller of ``shape.sphere`` with its default subdivision."""
    saved = shape.sphere
    shape.sphere = functools.partial(saved, n)
    try:
        yield
    finally:
        shape.sphere = saved


def poses(n: int) -> list[tuple[float, float]]:
    rng = np.random.default_rng(0)
    return [(float(TILTS[i]), float(PANS[j])) for i, j in zip(rng.integers(0, len(TILTS), n),
                                                               rng.integers(0, len(PANS), n))]


def walk(n: int) -> list[tuple[float, float]]:
    """A random walk of the discrete env's moves: one grid cell in tilt or pan a step, from the frontal pose."""
    rng, (i, j), out = np.random.default_rng(0), (TILTS.index(0), PANS.index(0)), []
    for di, dj in rng.choice([(1, 0), (-1, 0), (0, 1), (0, -1)], n):
        i, j = min(max(i + di, 0), len(TILTS) - 1), min(max(j + dj, 0), len(PANS) - 1)
        out.append((float(TILTS[i]), float(PANS[j])))
    return out


def frames(backend: MujocoBackend, at: list[tuple[float, float]]) -> np.ndarray:
    out = []
    for tilt, pan in at:
        backend.reset(0, tilt, pan)
        out.append(backend.observation())
    return np.stack(out)


def render_ms(backend: MujocoBackend, at, repeats: int, scene_hook=None) -> float:
    """ms per observation at these poses, with ``scene_hook(mjvScene)`` applied after each update_scene."""
    fr = backend.renderer
    states = []
    for tilt, pan in at:
        backend.reset(0, tilt, pan)
        backend.observation()  # compiles the head once, frames the camera
        states.append(backend.data.qpos.copy())
    target, drawn = fr._target(backend.data)
    out = np.empty((backend.params.obs_size,) * 2 + (3,), np.uint8)

    def run():
        for q in states:
            backend.data.qpos[:] = q
            t, d = fr._target(backend.data)
            t.obs.update_scene(d, fr._gimbal, fr._obs_opt)
            t.obs.scene.nlight = fr._nlight
            if scene_hook is not None:
                scene_hook(t.obs.scene)
            t.obs.render(out=out)
    return best_ms(run, len(states), repeats)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=300, help="poses per row")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    at = poses(args.frames)
    live = load_faces(dataset="synthetic", progress=False)
    rows = []

    with MujocoBackend(live.grid, heads=live.heads) as backend:
        hops = walk(args.frames + 1)

        def fly():
            for tilt, pan in hops[1:]:
                backend.move_to(tilt, pan)
        backend.reset(0, *hops[0])
        rows.append(("flight, one grid cell a step (no render)", best_ms(fly, args.frames, args.repeats), None))
        shipped = frames(backend, at)
        rows.append(("live head, as the envs draw it", render_ms(backend, at, args.repeats), 0.0))
        rows.append(("live head, no light", render_ms(backend, at, args.repeats,
                                                       lambda s: setattr(s, "nlight", 0)), None))
        rows.append(("live head, no geometry (fixed cost)", render_ms(backend, at, args.repeats,
                                                                       lambda s: setattr(s, "ngeom", 0)), None))
        faces = backend.renderer.scene.live_heads.model(0).nmeshface
    for coarser in (1, 2):
        with skull_subdivisions(shape.SUBDIVISIONS - coarser), MujocoBackend(live.grid, heads=live.heads) as lod:
            diff = float(np.abs(frames(lod, at).astype(np.int16) - shipped).mean())
            label = (f"skull {coarser} subdivision{'s' if coarser > 1 else ''} coarser "
                     f"({lod.renderer.scene.live_heads.model(0).nmeshface:,} of {faces:,} triangles)")
            rows.append((label, render_ms(lod, at, args.repeats), diff))
    with MujocoBackend(live.grid) as backend:
        rows.append(("billboard, as the envs draw it", render_ms(backend, at, args.repeats), None))

    fly_ms = rows[0][1]
    print("| what | ms per step or frame | steps/s with the flight | mean abs pixel change |")
    print("|---|---:|---:|---:|")
    for label, ms, diff in rows:
        rate = 1e3 / ms if label.startswith("flight") else 1e3 / (fly_ms + ms)
        print(f"| {label} | {ms:.3f} | {rate:,.0f} | {'–' if diff is None else f'{diff:.2f}'} |")


if __name__ == "__main__":
    main()
