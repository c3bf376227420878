"""The paper's Pose Regressor baseline: the Table I CNN regressing tilt and pan, and a controller that moves
the drone towards frontal from its estimate."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..data import PANS, TILTS, FaceSet
from ..data.grid import OBS_SHAPE, check_target
from ..fields import AT_LEAST_1, NON_NEGATIVE, POSITIVE, SEED, UNIT, number_faults
from .network import TableINet
from .weights import load_table_i, save_table_i

FORMAT = "mjfrontal-pose-v1"
INPUT = "rgb-centred"  # (N, 3, 64, 64) float: RGB / 255 - 0.5, channels first
SCALE = torch.tensor([60.0, 90.0])  # the network predicts (tilt / 60, pan / 90)


def preprocess(obs_rgb: torch.Tensor) -> torch.Tensor:
    """(N, 64, 64, 3) RGB uint8 -> (N, 3, 64, 64) float in [-0.5, 0.5]."""
    return obs_rgb.permute(0, 3, 1, 2).to(torch.float32) / 255.0 - 0.5


# The range of each number field; every one is also checked finite, of its type (mjfrontal.fields).
POSE_NUMBER_RULES = {"epochs": AT_LEAST_1, "batch_size": AT_LEAST_1, "lr": POSITIVE, "weight_decay": NON_NEGATIVE,
                     "shift": NON_NEGATIVE, "brightness": UNIT, "seed": SEED}


@dataclass(frozen=True)
class PoseConfig:
    epochs: int = 40
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    shift: int = 3          # random translation of up to this many pixels (augmentation)
    brightness: float = 0.2  # random gain in [1 - b, 1 + b]
    flip: bool = True       # mirror images with the pan negated
    seed: int = 0

    def __post_init__(self):
        bad = number_faults(self, POSE_NUMBER_RULES)
        if not isinstance(self.flip, bool):
            bad.append(f"flip={self.flip!r} (expected True or False)")
        if bad:
            raise ValueError("invalid pose regressor config: " + ", ".join(bad))


def _grid_samples(faces: FaceSet, series: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor]:
    images = torch.from_numpy(np.ascontiguousarray(faces.grid[list(series)])).reshape(-1, *OBS_SHAPE)
    poses = torch.tensor([(t, p) for t in TILTS for p in PANS], dtype=torch.float32).repeat(len(series), 1)
    return images, poses


def _augment(x: torch.Tensor, y: torch.Tensor, cfg: PoseConfig, g: torch.Generator):
    if cfg.flip:
        flip = torch.rand(len(x), generator=g) < 0.5
        x = torch.where(flip[:, None, None, None], x.flip(-1), x)
        y = torch.where(flip[:, None], y * torch.tensor([1.0, -1.0]), y)
    if cfg.shift:
        dx, dy = (int(v) for v in torch.randint(-cfg.shift, cfg.shift + 1, (2,), generator=g))
        x = torch.roll(x, shifts=(dy, dx), dims=(2, 3))
    if cfg.brightness:
        gain = 1 + (torch.rand(len(x), 1, 1, 1, generator=g) * 2 - 1) * cfg.brightness
        x = (x + 0.5) * gain - 0.5
    return x, y


class PoseFit:
    """One fit of the Table I CNN to (tilt, pan) of every grid image of ``series``, an epoch at a time;
    deterministic for a seed. :meth:`tensors` and :meth:`state` hold everything the next epoch depends on (the
    network with its batch norm statistics, AdamW's state, the schedule, the augmentation's generator and
    torch's global RNG; numpy's and Python's are not drawn), so a fit restored from them (:meth:`restore`)
    goes on bit for bit as if never stopped."""

    def __init__(self, faces: FaceSet, series: tuple[int, ...], cfg: PoseConfig):
        self.cfg, self.epoch = cfg, 0
        torch.manual_seed(cfg.seed)
        self.g = torch.Generator().manual_seed(cfg.seed)
        images, poses = _grid_samples(faces, series)
        self.x_all, self.y_all = preprocess(images), poses / SCALE
        self.net = TableINet(n_outputs=2)
        self.opt = torch.optim.AdamW(self.net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.sched = torch.optim.lr_scheduler.OneCycleLR(
            self.opt, cfg.lr, total_steps=cfg.epochs * -(-len(self.x_all) // cfg.batch_size))
        self.net.train()

    def run_epoch(self) -> None:
        cfg, net, opt = self.cfg, self.net, self.opt
        for idx in torch.randperm(len(self.x_all), generator=self.g).split(cfg.batch_size):
            x, y = _augment(self.x_all[idx], self.y_all[idx], cfg, self.g)
            loss = torch.nn.functional.smooth_l1_loss(net(x), y, beta=0.1)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            self.sched.step()
        self.epoch += 1

    def tensors(self) -> dict[str, torch.Tensor]:
        out = {f"net.{k}": v for k, v in self.net.state_dict().items()}
        out |= {f"opt.{i}.{name}": value for i, state in self.opt.state_dict()["state"].items()
                for name, value in state.items()}
        out |= {"rng.generator": self.g.get_state(), "rng.torch": torch.get_rng_state()}
        return {k: v.detach().contiguous().clone() for k, v in out.items()}

    def state(self) -> dict:
        groups = [{k: v for k, v in g.items() if k != "params"} for g in self.opt.state_dict()["param_groups"]]
        return {"epoch": self.epoch, "param_groups": groups, "schedule": self.sched.state_dict()}

    def restore(self, tensors: dict[str, torch.Tensor], state: dict) -> None:
        """Continue from what :meth:`tensors` and :meth:`state` gave (a KeyError, ValueError or RuntimeError
        when they do not fit this fit's network and optimizer)."""
        self.net.load_state_dict({k[4:]: v for k, v in tensors.items() if k.startswith("net.")})
        per_param: dict[int, dict] = {}
        for key, value in tensors.items():
            if key.startswith("opt."):
                index, name = key[4:].split(".", 1)
                per_param.setdefault(int(index), {})[name] = value
        groups = self.opt.state_dict()["param_groups"]
        if len(state["param_groups"]) != len(groups):
            raise ValueError(f"{len(state['param_groups'])} optimizer parameter groups, expected {len(groups)}")
        self.opt.load_state_dict({"state": per_param, "param_groups": [
            {**saved, "betas": tuple(saved["betas"]), "params": g["params"]}
            for saved, g in zip(state["param_groups"], groups, strict=True)]})
        self.sched.load_state_dict(state["schedule"])
        self.g.set_state(tensors["rng.generator"])
        torch.set_rng_state(tensors["rng.torch"])
        self.epoch = int(state["epoch"])

    def finish(self) -> TableINet:
        return self.net.eval()


def train_pose_regressor(faces: FaceSet, series: tuple[int, ...], cfg: PoseConfig = PoseConfig(),
                         progress: bool = True) -> TableINet:
    """Fit the Table I CNN to (tilt, pan) of every grid image of ``series``; deterministic for a seed."""
    fit = PoseFit(faces, series, cfg)
    for _ in tqdm(range(cfg.epochs), desc="pose regressor", unit="epoch", disable=not progress):
        fit.run_epoch()
    return fit.finish()


@torch.inference_mode()
def predict(net: TableINet, obs_rgb: np.ndarray) -> np.ndarray:
    """(N, 64, 64, 3) uint8 -> (N, 2) estimated (tilt, pan) in degrees."""
    return (net(preprocess(torch.as_tensor(np.ascontiguousarray(obs_rgb)))) * SCALE).numpy()


def pose_errors(net: TableINet, faces: FaceSet, series: tuple[int, ...]) -> tuple[float, float]:
    """Mean absolute tilt and pan error (degrees) over every grid image of ``series``."""
    images, poses = _grid_samples(faces, series)
    err = np.abs(predict(net, images.numpy()) - poses.numpy()).mean(axis=0)
    return float(err[0]), float(err[1])


class PoseControllerAgent:
    """Moves towards the target shot (frontal by default) from the regressor's pose estimate: the larger
    normalised error first, stay inside half a grid step (7.5 degrees). Any target works without retraining:
    the agent is conditioned on it."""

    def __init__(self, net: TableINet, name: str = "pose regressor", deadband: float = 7.5,
                 target: tuple[float, float] = (0.0, 0.0)):
        self.net, self.name, self.deadband = net.eval(), name, deadband
        self.target = check_target(target)

    def act(self, obs: np.ndarray, info: dict) -> int:
        tilt, pan = predict(self.net, obs[None])[0] - np.asarray(self.target)
        if max(abs(tilt), abs(pan)) <= self.deadband:
            return 0
        if abs(pan) / 90.0 >= abs(tilt) / 60.0 and abs(pan) > self.deadband:
            return 3 if pan > 0 else 4  # left lowers the pan, right raises it
        return 1 if tilt > 0 else 2  # up lowers the tilt, down raises it


def save_pose_net(net: TableINet, path: str | os.PathLike, **metadata) -> Path:
    return save_table_i(net, path, FORMAT, INPUT, **metadata)


def load_pose_net(path: str | os.PathLike) -> TableINet:
    return load_table_i(path, FORMAT, INPUT, n_outputs=2, what="mjfrontal pose regressor")
