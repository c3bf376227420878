"""The sim-to-real DQN's first stage: a pose regressor fit on the same procedural set, whose convolutions the
DQN then starts from and keeps fixed (``DQNConfig.init_from`` and ``freeze``).

A regressor's features are made to read the pose and nothing else of the face, which is what carries from the
procedural heads to real ones (its controller flies real faces better than a DQN trained from scratch on the
same images); the DQN learns its dense layers on top."""
from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path

from ..agents.pose import PoseConfig, save_pose_net, train_pose_regressor
from ..agents.init_from import trunk_tensors
from ..agents.weights import read_metadata

# 12 epochs over the set's train images; the main job's trunk ships as models/sim2real-pose.safetensors
TRUNK_CONFIG = PoseConfig(epochs=12)


def pose_trunk(faces, path: str | os.PathLike, config: PoseConfig = TRUNK_CONFIG, progress: bool = True) -> Path:
    """The pose regressor of ``faces``' train split at ``path``: trained and written (atomically) if the file
    is not there yet, else the one there, so a rerun after a kill reuses it. A file found there is reused only
    if its metadata names this data set and this config (the seed included), and is checked readable and
    finite; anything else is refused, naming what differs."""
    path = Path(path)
    expected = {"data": faces.source, "config": json.dumps(asdict(config))}
    if path.exists():
        found = read_metadata(path)
        for key, value in expected.items():
            if found.get(key) != value:
                raise ValueError(f"{path} was fit with another {key} than this run's: it holds {key}="
                                 f"{found.get(key)!r}, this run needs {value!r}; delete it to fit the trunk again, "
                                 "or use another --out")
        trunk_tensors(path)
        return path
    net = train_pose_regressor(faces, faces.splits()["train"], config, progress=progress)
    return save_pose_net(net, path, **expected)
