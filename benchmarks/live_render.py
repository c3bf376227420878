"""Where a live-head step's time goes, on one core, in one run: the flight, and the observation of a live head at
each level of detail (``HEAD_DETAILS``) against the billboard's, with each level's pixel error against "full".

    python benchmarks/live_render.py [--frames 300] [--repeats 3] [--sheet docs/live_head_detail.png]

Rows, each the best of ``--repeats``:
  - flight: ``move_to`` along a random walk of the discrete env's one-cell moves (physics and controller, no render);
  - the observation of a live head at each level of detail, as the envs draw it (the frame's billboard pick, the
    render model synced to the flown state, update_scene, render, read back; 64x64), with its triangles (mean
    over the 30 heads), its ms against the billboard's, and its pixel error against "full": mean abs and 99th
    percentile of |difference| over every pixel and channel of the frames, in grey levels of 255;
  - the billboard's observation, as the envs draw it.
The poses are ``--frames`` (series, tilt, pan) drawn from ``default_rng(0)``: every series alike, tilt and pan
uniform over the MDP's continuous ranges. ``--sheet`` writes a contact sheet of a few persons at each level
beside "full". Software rendering (llvmpipe under EGL here) sets most of the cost, so a GPU's EGL would give
other figures.
"""
import argparse
import os
import time

import cv2
import numpy as np
import torch

from mjfrontal.data import PANS, TILTS, load_faces
from mjfrontal.data.grid import PAN_RANGE, TILT_RANGE
from mjfrontal.data.head_detail import HEAD_DETAIL, HEAD_DETAILS
from mjfrontal.sim import MujocoBackend


def best_ms(run, n: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best / n


def poses(n: int, n_series: int) -> list[tuple[int, float, float]]:
    rng = np.random.default_rng(0)
    return [(int(s), float(t), float(p)) for s, t, p in zip(rng.integers(0, n_series, n), rng.uniform(*TILT_RANGE, n),
                                                            rng.uniform(*PAN_RANGE, n), strict=True)]


def walk(n: int) -> list[tuple[float, float]]:
    """A random walk of the discrete env's moves: one grid cell in tilt or pan a step, from the frontal pose."""
    rng, (i, j), out = np.random.default_rng(0), (TILTS.index(0), PANS.index(0)), []
    for di, dj in rng.choice([(1, 0), (-1, 0), (0, 1), (0, -1)], n):
        i, j = min(max(i + di, 0), len(TILTS) - 1), min(max(j + dj, 0), len(PANS) - 1)
        out.append((float(TILTS[i]), float(PANS[j])))
    return out


def frames(backend: MujocoBackend, at) -> np.ndarray:
    out = []
    for series, tilt, pan in at:
        backend.reset(series, tilt, pan)
        out.append(backend.observation())
    return np.stack(out)


def render_ms(backend: MujocoBackend, at, repeats: int) -> float:
    """ms per observation at these poses (the drone placed beforehand: the clock runs over the render alone)."""
    states = []
    for series, tilt, pan in at:
        backend.reset(series, tilt, pan)
        backend.observation()  # compiles the series' head once
        states.append((series, backend.data.qpos.copy()))
    renderer, data = backend.renderer, backend.data
    out = np.empty((backend.params.obs_size,) * 2 + (3,), np.uint8)

    def run():
        for series, q in states:
            renderer.series = series
            data.qpos[:] = q
            renderer.observation(data, out)
    return best_ms(run, len(states), repeats)


def pixel_error(frames: np.ndarray, full: np.ndarray) -> tuple[float, float]:
    diff = np.abs(frames.astype(np.int16) - full)
    return float(diff.mean()), float(np.percentile(diff, 99))


def sheet(path: str, levels: dict, errors: dict, persons=(0, 7, 13, 22), poses_=((0, 0), (15, -45), (-30, 75)),
          scale: int = 2) -> None:
    """Rows: the levels ("full" first), each labelled with its error; columns: persons x poses."""
    rows = []
    for name, backend in levels.items():
        cells = [frames(backend, [(s, t, p)])[0] for s in persons for t, p in poses_]
        row = np.hstack([np.pad(c, ((2, 2), (2, 2), (0, 0)), constant_values=255) for c in cells])
        row = cv2.resize(row, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
        mean, p99 = errors[name]
        label = np.full((row.shape[0], 200, 3), 255, np.uint8)
        tri = backend.renderer.scene.live_heads.model(persons[0]).nmeshface
        for k, text in enumerate((name, f"{tri:,} triangles", f"mean |d| {mean:.2f}", f"p99 |d| {p99:.0f}")):
            cv2.putText(label, text, (6, 28 + 26 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
        rows.append(np.hstack([label, row]))
    cv2.imwrite(path, cv2.cvtColor(np.vstack(rows), cv2.COLOR_RGB2BGR))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=300, help="poses per row")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sheet", default=None, help="write the contact sheet of the levels to this PNG")
    args = parser.parse_args()
    torch.set_num_threads(1)
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    live = load_faces(dataset="synthetic", progress=False)
    at = poses(args.frames, live.n_series)
    levels = {name: MujocoBackend(live.grid, heads=live.heads, head_detail=name) for name in HEAD_DETAILS}
    billboard = MujocoBackend(live.grid)
    try:
        backend, hops = levels["full"], walk(args.frames + 1)

        def fly():
            for tilt, pan in hops[1:]:
                backend.move_to(tilt, pan)
        backend.reset(0, *hops[0])
        fly_ms = best_ms(fly, args.frames, args.repeats)
        full = frames(levels["full"], at).astype(np.int16)
        errors = {name: pixel_error(frames(b, at), full) for name, b in levels.items()}
        board_ms = render_ms(billboard, at, args.repeats)
        ms = {name: render_ms(b, at, args.repeats) for name, b in levels.items()}
        print(f"{args.frames} poses (series, tilt, pan), best of {args.repeats}; default level {HEAD_DETAIL!r}")
        print("| what | triangles | ms per step or frame | vs billboard frame | steps/s with the flight "
              "| mean abs pixel error | p99 pixel error |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        print(f"| flight, one grid cell a step (no render) | – | {fly_ms:.3f} | – | {1e3 / fly_ms:,.0f} | – | – |")
        for name, b in levels.items():
            heads = b.renderer.scene.live_heads
            tri = np.mean([heads.model(s).nmeshface for s in heads.built()])
            mean, p99 = errors[name]
            print(f"| live head, `{name}` | {tri:,.0f} | {ms[name]:.3f} | {ms[name] / board_ms:.1f}× "
                  f"| {1e3 / (fly_ms + ms[name]):,.0f} | {mean:.2f} | {p99:.0f} |")
        print(f"| billboard | 2 | {board_ms:.3f} | 1.0× | {1e3 / (fly_ms + board_ms):,.0f} | – | – |")
        if args.sheet:
            sheet(args.sheet, levels, errors)
    finally:
        for b in (*levels.values(), billboard):
            b.close()


if __name__ == "__main__":
    main()
