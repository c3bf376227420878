"""The paper's pose regressor baseline: fit on the train persons, scored by its mean absolute error on the test
persons and by its controller flown through the paper's protocol (Table II)."""
from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path

from ..agents.pose import PoseConfig, PoseControllerAgent, pose_errors, save_pose_net, train_pose_regressor
from ..evaluation import as_dicts, evaluate, markdown_table
from ..evaluation.protocol import PAPER_EPISODES
from ..files import atomic_write


def train_pose(config: PoseConfig, faces, out: str | os.PathLike, *, backend: str = "lookup",
               episodes: int = PAPER_EPISODES, progress: bool = True) -> dict:
    """Fit the regressor on ``faces``' train split and write it to ``out`` (a .safetensors), its scores beside
    it (``out`` with .json): the test split's mean abs tilt/pan and the protocol's rows on ``backend``."""
    out = Path(out)
    splits = faces.splits()
    net = train_pose_regressor(faces, splits["train"], config, progress=progress)
    tilt, pan = pose_errors(net, faces, splits["test"])
    print(f"pose regressor on the test persons ({faces.source}): mean abs tilt {tilt:.2f}°, pan {pan:.2f}° "
          "(paper, HPID: 16.67°, 13.71°)")
    save_pose_net(net, out, data=faces.source, config=json.dumps(asdict(config)))
    results = evaluate(PoseControllerAgent(net), faces=faces, backend=backend, episodes=episodes)
    print(markdown_table(results))
    summary = {"data": faces.source, "config": asdict(config), "test_abs_tilt": tilt, "test_abs_pan": pan,
               "protocol": as_dicts(results), "path": str(out)}
    with atomic_write(out.with_suffix(".json")) as tmp:
        tmp.write_text(json.dumps({k: v for k, v in summary.items() if k != "path"}, indent=2))
    return summary
