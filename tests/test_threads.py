"""The main job's result does not depend on the machine's core count: its stages run on the config's pinned
torch threads (DQNConfig.torch_threads), whatever the process's default. A short main job (the pose trunk
fit, then the DQN on its frozen convolutions, as `mjfrontal train` runs the sim-to-real recipe) run in
processes with 1 and 2 default threads gives the same tensors, bit for bit (the pose fit alone, unpinned,
differs between 1 and 2 threads here)."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file

REPO = Path(__file__).resolve().parents[1]

JOB = """
import sys
from dataclasses import replace
import numpy as np, torch
from mjfrontal.agents.pose import PoseConfig
from mjfrontal.data import FaceSet
from mjfrontal.training import get_preset
from mjfrontal.training.dqn import train_dqn
from mjfrontal.training.trunk import pose_trunk

threads, crops, out = int(sys.argv[1]), np.load(sys.argv[2]), sys.argv[3]
torch.set_num_threads(threads)  # the process's default, as a machine with that many cores gives it
faces = FaceSet(crops=crops, views=crops, source="4 procedural persons", train_persons=2)
config = get_preset("smoke", select_on="test", freeze="convolutions", augment_shift=4, total_steps=200,
                    eval_every=200, eval_episodes=4)
trunk = pose_trunk(faces, out + "/trunk.safetensors", PoseConfig(epochs=2, seed=config.seed), progress=False,
                   threads=config.resolved().torch_threads)  # as the main job runs its first stage
train_dqn(config.replace(init_from=str(trunk)), faces, out, progress=False)
assert torch.get_num_threads() == threads
"""


def test_a_short_main_job_gives_the_same_tensors_on_one_and_two_threads(tmp_path, billboard_faces):
    crops = tmp_path / "crops.npy"
    np.save(crops, billboard_faces.crops[:8])  # 4 persons, 2 of them trained on
    for threads in (1, 2):
        env = os.environ | {"OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
        done = subprocess.run([sys.executable, "-c", JOB, str(threads), str(crops), str(tmp_path / f"t{threads}")],
                              cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-3000:]
    for name in ("trunk.safetensors", "weights/step_0000200.safetensors", "best.safetensors"):
        a, b = (load_file(str(tmp_path / f"t{threads}" / name)) for threads in (1, 2))
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name
    assert (tmp_path / "t1" / "table3.csv").read_bytes() == (tmp_path / "t2" / "table3.csv").read_bytes()
