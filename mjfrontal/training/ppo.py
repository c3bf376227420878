"""PPO on the continuous env: commanded tilt/pan rates, the Table I network as a shared actor-critic trunk.

Why PPO and not SAC: SAC updates an actor and two critics on a batch every env step, PPO reuses each rollout
sample for a few epochs, which is many times cheaper a step on a CPU (measured: docs/beyond.md and
docs/benchmarks.md).

Run folder (``out_dir``):
  config.json                  the PPOConfig
  log.csv                      per rollout: step, mean episode reward, steps/s
  evals.csv                    the paper's protocol (continuous env, the same grid starts) per checkpoint
  weights/step_XXXXXXX.safetensors  the actor (TableINet with 2 outputs) at each checkpoint
  best.safetensors             the checkpoint with the highest train-split mean reward
"""
from __future__ import annotations

import dataclasses
import json
import os
import time
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecTransposeImage
from tqdm.auto import tqdm

from ..agents.fast_extractor import FastTableIExtractor
from ..agents.init_from import load_trunk, trunk_tensors
from ..agents.network import standalone_net
from ..agents.rates import RateAgent, save_rate_net
from ..envs.backends import BACKENDS
from ..envs.base import check_look_strength
from ..envs.continuous import FrontalShotContinuousEnv
from ..evaluation.protocol import PAPER_SEED, PAPER_STEPS
from ..fields import AT_LEAST_1, DISCOUNT, NON_NEGATIVE, POSITIVE, SEED, UNIT, number_faults
from .config import bf16_supported, torch_threads
from .cycle import Evaluations
from .logs import CsvTable, write_records

EVAL_FIELDS = ("step", "train_reward", "train_tilt", "train_pan", "train_sign_changes", "train_reversals",
               "test_reward", "test_tilt", "test_pan", "test_sign_changes", "test_reversals")


# The range of each number field; every one is also checked finite, of its type (mjfrontal.fields).
# ent_coef and log_std_init may be of either sign.
PPO_NUMBER_RULES = {
    **dict.fromkeys(("total_steps", "n_envs", "n_steps", "batch_size", "n_epochs", "max_episode_steps",
                     "eval_every", "eval_episodes", "eval_steps", "torch_threads"), AT_LEAST_1),
    **dict.fromkeys(("learning_rate", "clip_range", "max_grad_norm"), POSITIVE),
    **dict.fromkeys(("vf_coef", "head_speed"), NON_NEGATIVE),
    "gamma": DISCOUNT, "gae_lambda": UNIT, "look_strength": UNIT, "seed": SEED, "eval_seed": SEED,
}


@dataclass(frozen=True)
class PPOConfig:
    preset: str = "default"
    total_steps: int = 150_000
    n_envs: int = 4  # one process: the envs step in turn, their observations batched for the network
    n_steps: int = 256  # per env and rollout
    batch_size: int = 128
    n_epochs: int = 4
    learning_rate: float = 3e-4
    gamma: float = 0.95
    gae_lambda: float = 0.9
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -0.5
    max_episode_steps: int = 50
    backend: str = "mujoco"
    reward: str = "paper"
    head_motion: str | None = None  # train on a moving subject (see the env's head_motion)
    head_speed: float = 5.0
    # Domain randomisation of the live heads' render in the training envs (the env's look_strength: a strength in
    # [0, 1], 0 off); the evaluations see the plain render
    look_strength: float = 0.0
    # Start the trunk (convolutions and the 128-64 dense layers) from another Table I network we trained
    # (a DQN, a pose regressor or a continuous agent .safetensors); None: from scratch
    init_from: str | None = None
    eval_every: int = 50_000
    eval_episodes: int = 100
    eval_steps: int = PAPER_STEPS
    eval_seed: int = PAPER_SEED
    seed: int = 1
    torch_threads: int = 1
    bf16: bool | None = None  # None: where the CPU has native bf16

    def __post_init__(self):
        bad = number_faults(self, PPO_NUMBER_RULES)
        if self.backend not in BACKENDS:
            bad.append(f"backend={self.backend!r} (expected one of {BACKENDS})")
        if bad:
            raise ValueError("invalid PPO config: " + ", ".join(bad))

    def replace(self, **changes) -> PPOConfig:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


PPO_PRESETS = {
    "default": PPOConfig(),
    "smoke": PPOConfig(preset="smoke", total_steps=512, n_envs=2, n_steps=64, batch_size=32, n_epochs=2,
                       backend="lookup", eval_every=256, eval_episodes=6, eval_steps=5, seed=0),
}


def get_ppo_preset(name: str, **overrides) -> PPOConfig:
    if name not in PPO_PRESETS:
        raise ValueError(f"unknown PPO preset {name!r}: expected one of {sorted(PPO_PRESETS)}")
    return PPO_PRESETS[name].replace(**overrides)


def make_vec_env(config: PPOConfig, faces) -> VecTransposeImage:
    def make(rank: int):
        return lambda: Monitor(FrontalShotContinuousEnv(
            faces=faces, split="train", backend=config.backend, reward=config.reward,
            max_episode_steps=config.max_episode_steps, head_motion=config.head_motion,
            head_speed=config.head_speed, look_strength=config.look_strength))

    return VecTransposeImage(DummyVecEnv([make(i) for i in range(config.n_envs)]))


def make_ppo(config: PPOConfig, env) -> PPO:
    model = PPO("CnnPolicy", env, n_steps=config.n_steps, batch_size=config.batch_size, n_epochs=config.n_epochs,
                learning_rate=config.learning_rate, gamma=config.gamma, gae_lambda=config.gae_lambda,
                clip_range=config.clip_range, ent_coef=config.ent_coef, vf_coef=config.vf_coef,
                max_grad_norm=config.max_grad_norm, seed=config.seed, device="cpu", verbose=0,
                policy_kwargs={"features_extractor_class": FastTableIExtractor, "net_arch": [],
                               "log_std_init": config.log_std_init})
    if config.init_from:
        load_trunk(model.policy.features_extractor, config.init_from)
    model.policy.to(memory_format=torch.channels_last)  # type: ignore[call-overload]  # torch's stubs omit it
    extractor = cast(FastTableIExtractor, model.policy.features_extractor)  # policy_kwargs' class
    extractor.bf16 = bf16_supported() if config.bf16 is None else config.bf16
    return model


class _Progress(BaseCallback):
    model: PPO
    pbar: tqdm  # from the training's start

    def __init__(self, run: _Run, progress: bool):
        super().__init__()
        self.run, self.progress = run, progress
        self._t, self._step = 0.0, 0  # set at the training's start

    def _on_training_start(self) -> None:
        self.pbar = tqdm(total=self.run.config.total_steps, unit="step", desc="PPO", disable=not self.progress,
                         dynamic_ncols=True, smoothing=0.1)
        self._t, self._step = time.perf_counter(), 0

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        now, step = time.perf_counter(), self.num_timesteps
        rewards = [ep["r"] for ep in self.model.ep_info_buffer or ()]
        row = {"step": step, "episode_reward": float(np.mean(rewards)) if rewards else float("nan"),
               "steps_per_s": (step - self._step) / max(now - self._t, 1e-9)}
        self.run.log.append(row)
        self.pbar.update(step - self._step)
        self.pbar.set_postfix(R=f"{row['episode_reward']:.1f}", refresh=False)
        self._t, self._step = now, step

    def _on_rollout_start(self) -> None:
        if self.num_timesteps and self.num_timesteps // self.run.config.eval_every > self.run.evaluated:
            started = time.perf_counter()
            self.run.checkpoint(self.model)
            self._t += time.perf_counter() - started

    def _on_training_end(self) -> None:
        self.run.checkpoint(self.model)
        self.pbar.update(self.num_timesteps - self._step)
        self.pbar.close()


class _Run:
    def __init__(self, config: PPOConfig, faces, out: Path, progress: bool):
        self.config, self.out = config, out
        self.log = CsvTable(out / "log.csv", ("step", "episode_reward", "steps_per_s"))
        self.evals = Evaluations(out, CsvTable(out / "evals.csv", EVAL_FIELDS), _line, progress, continuous=True,
                                 episodes=config.eval_episodes, seed=config.eval_seed, steps=config.eval_steps,
                                 faces=faces, backend=config.backend, reward=config.reward)
        self.evaluated = 0

    def checkpoint(self, model: PPO) -> None:
        step = model.num_timesteps
        rows = self.evals.table.rows()
        if rows and rows[-1]["step"] == step:
            return
        self.evaluated = step // self.config.eval_every
        # (the copy's construction draws its initial weights from the run's torch RNG, as it always has)
        extractor = cast(FastTableIExtractor, model.policy.pi_features_extractor)  # policy_kwargs' class
        net = standalone_net(extractor, model.policy.action_net)
        save_rate_net(net, self.evals.weights_path(step), step=str(step), algorithm="PPO",
                      backend=self.config.backend)
        self.evals.run(step, RateAgent(net, f"PPO step {step}"))


def _line(row: dict) -> str:
    return (f"step {int(row['step']):>8,}  train {row['train_reward']:6.2f} / {row['train_tilt']:5.2f} / "
            f"{row['train_pan']:5.2f}   test {row['test_reward']:6.2f} / {row['test_tilt']:5.2f} / "
            f"{row['test_pan']:5.2f}  (reward / tilt / pan)")


def train_ppo(config: PPOConfig, faces, out_dir: str | os.PathLike, progress: bool = True,
              records: dict[str, dict] | None = None) -> dict:
    """Train a PPO agent in a new run folder; returns a summary (evaluations, best checkpoint, speed).
    ``records``: JSON files (name: content) written beside config.json once the inputs are checked."""
    out = Path(out_dir)
    if (out / "config.json").exists():
        raise FileExistsError(f"{out} already holds a run: choose another folder")
    if config.init_from:
        trunk_tensors(config.init_from)  # a bad file fails before the run folder is written
    check_look_strength(config.look_strength, config.backend, faces)  # and so does randomisation without live heads
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(config.to_dict(), indent=1))
    write_records(out, records)
    started = time.perf_counter()
    with torch_threads(config.torch_threads), closing(make_vec_env(config, faces)) as env:
        model = make_ppo(config, env)
        run = _Run(config, faces, out, progress)
        model.learn(total_timesteps=config.total_steps, callback=_Progress(run, progress))
        seconds = time.perf_counter() - started
        best = run.evals.best_row()
        assert best is not None  # the run's end was evaluated
        return {"out_dir": str(out), "steps": model.num_timesteps, "seconds": seconds,
                "steps_per_s": model.num_timesteps / seconds, "evals": run.evals.table.rows(),
                "best": {"step": int(best["step"]), "path": str(out / "best.safetensors")}}
