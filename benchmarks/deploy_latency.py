"""Per-frame latency of the Q-network on one core, batch 1: torch (eager, inference mode) against the ONNX
export run by onnxruntime, in one run. Goal for on-drone use: <= 0.1 ms per frame.

    python benchmarks/deploy_latency.py --agent keras:../shared/reference/final.model
"""
import argparse
import os
import tempfile
import time

import numpy as np
import torch

from mjfrontal.agents import make_agent
from mjfrontal.deploy import OnnxAgent, export_onnx


def per_frame_ms(q_values, frames, repeats: int) -> float:
    for x in frames[:50]:
        q_values(x)  # warm-up
    best = float("inf")
    for _ in range(repeats):  # the best of several passes: the least disturbed by the other core's work
        t = time.perf_counter()
        for x in frames:
            q_values(x)
        best = min(best, (time.perf_counter() - t) / len(frames) * 1e3)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", required=True, help="keras:PATH or a DQN .safetensors")
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    torch.set_num_threads(1)
    agent = make_agent(args.agent)
    frames = np.random.default_rng(0).integers(0, 256, (args.frames, 64, 64, 3), dtype=np.uint8)
    with tempfile.TemporaryDirectory() as tmp:
        onnx = OnnxAgent(export_onnx(agent, os.path.join(tmp, "q.onnx")))
        torch_ms = per_frame_ms(agent.q_values, frames, args.repeats)
        onnx_ms = per_frame_ms(onnx.q_values, frames, args.repeats)
        diff = max(np.abs(onnx.q_values(x) - agent.q_values(x)).max() for x in frames[:200])
    print(f"per-frame latency, batch 1, 1 core ({args.frames} frames, best of {args.repeats}):")
    print(f"  torch eager    {torch_ms:.3f} ms")
    print(f"  onnxruntime    {onnx_ms:.3f} ms   ({torch_ms / onnx_ms:.1f}x faster)")
    print(f"  max |Q_onnx - Q_torch| over 200 frames: {diff:.2e}")


if __name__ == "__main__":
    main()
