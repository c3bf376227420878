"""DQN training on the discrete env, with the paper's Table III evaluations along the way.

Run folder layout (``out_dir``):
  config.json                    the resolved DQNConfig
  data.json                      the data sets' fingerprints (FaceSet.fingerprint: source, persons, SHA-256 of
                                 the crops), as every checkpoint's state.json records them, checked on resume
  log.csv, tb/                   per-episode log and its TensorBoard scalars
  table3.csv                     one protocol evaluation per checkpoint (step 0 is the untrained "Initial")
  weights/step_XXXXXXX.safetensors  the Table I network at each checkpoint (see weights.py)
  best.safetensors               the checkpoint with the highest mean reward on the split ``select_on`` names
                                 (train, as the paper chose)
  real_hpid.csv                  with ``real_faces``: the same evaluation on the real HPID, for information only
  checkpoints/step_XXXXXXX/      full state for resuming (the newest ``keep_checkpoints``)
"""
from __future__ import annotations

import json
import math
import os
import shutil
import time
import warnings
from contextlib import closing
from functools import partial
from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecTransposeImage
from torch import nn
from tqdm.auto import tqdm

from ..accel.optim import FusedRMSprop
from ..agents.augment import RandomShift
from ..agents.fast_dqn import FastDoubleDQN, fast_policy_kwargs
from ..agents.init_from import load_trunk, trunk_tensors
from ..agents.network import TableINet, standalone_net
from ..agents.policies import QNetworkAgent
from ..agents.qnet import average_qnets, rgb01_preprocess, save_qnet
from ..envs.frontal_shot import FrontalShotEnv
from .checkpoint import (
    differences,
    latest_checkpoint,
    list_checkpoints,
    load_checkpoint,
    read_checkpoint,
    save_checkpoint,
)
from .config import DQNConfig, check_freeze, torch_threads
from .cycle import Evaluations
from .logs import LOG_FIELDS, REAL_FIELDS, TABLE3_FIELDS, TABLE3_HEADER, CsvTable, Scalars, table3_line, write_records

# Settings a resumed run may change; any other difference from the run's config.json is an error.
RESUMABLE_CHANGES = ("total_steps", "eval_every", "eval_episodes", "keep_checkpoints", "torch_threads", "bf16",
                     "target_cache", "fused", "td_thread", "native", "average")


def make_env(config: DQNConfig, faces) -> VecTransposeImage:
    env = FrontalShotEnv(faces=faces, split="train", backend=config.backend, reward=config.reward, target=config.target,
                         max_episode_steps=config.max_episode_steps)
    return VecTransposeImage(DummyVecEnv([lambda: Monitor(env)]))


def make_model(config: DQNConfig, env) -> FastDoubleDQN:
    """The SB3 DoubleDQN for a resolved ``config`` (seeded: the same config gives the same initial network)."""
    policy_kwargs = fast_policy_kwargs() | {
        "optimizer_class": FusedRMSprop if config.fused else torch.optim.RMSprop,
        "optimizer_kwargs": {"alpha": config.rmsprop_alpha, "eps": config.rmsprop_eps,
                             "momentum": config.rmsprop_momentum, "centered": config.rmsprop_centered,
                             "foreach": True}}
    model = FastDoubleDQN(
        "CnnPolicy", env, learning_rate=config.learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size, tau=1.0, gamma=config.gamma,
        train_freq=(config.train_freq, "step"), gradient_steps=config.gradient_steps,
        replay_buffer_kwargs={"handle_timeout_termination": config.bootstrap_on_truncation},
        target_update_interval=config.target_update_interval, exploration_fraction=config.exploration_fraction,
        exploration_initial_eps=config.exploration_initial_eps, exploration_final_eps=config.exploration_final_eps,
        max_grad_norm=math.inf if config.max_grad_norm is None else config.max_grad_norm,
        policy_kwargs=policy_kwargs, seed=config.seed, device="cpu", verbose=0,
        **config.speed().flags(), huber_delta=config.huber_delta,
        augment=RandomShift(config.augment_shift) if config.augment_shift else None)
    for module in model.policy.modules():
        if isinstance(module, nn.BatchNorm2d):
            module.momentum = config.bn_momentum
    if config.init_from:
        load_trunk(model.q_net.features_extractor, config.init_from)
        model.q_net_target.load_state_dict(model.q_net.state_dict())
        model.invalidate_caches()
    model.freeze(config.freeze)
    return model


class TrainingCallback(BaseCallback):
    """Progress bar, per-episode log, and every ``eval_every`` steps: checkpoint, protocol evaluation, best."""

    model: FastDoubleDQN
    pbar: tqdm  # from the training's start

    def __init__(self, run: Run, progress: bool):
        super().__init__()
        self.run, self.progress = run, progress
        self._pending = 0
        self._last_t, self._last_step = 0.0, 0  # set at the training's start

    def _on_training_start(self) -> None:
        self.pbar = tqdm(total=self.run.config.total_steps, initial=self.num_timesteps, unit="step",
                         desc="DQN", disable=not self.progress, dynamic_ncols=True, smoothing=0.05)
        self.run.catch_up(self.model)
        self._last_t, self._last_step = time.perf_counter(), self.num_timesteps

    def _on_step(self) -> bool:
        self._pending += 1
        for i, done in enumerate(self.locals["dones"]):
            if done:
                self._log_episode(self.locals["infos"][i]["episode"])
        return True

    def _log_episode(self, episode: dict) -> None:
        now, step = time.perf_counter(), self.num_timesteps
        stats = self.model.pop_train_stats()
        eps = self.model.exploration_schedule(1.0 - step / self.model._total_timesteps)
        row = {"step": step, "episode": self.model._episode_num + 1, "episode_reward": float(episode["r"]),
               "epsilon": float(eps), "mean_q": stats["mean_q"], "loss": stats["loss"],
               "steps_per_s": (step - self._last_step) / max(now - self._last_t, 1e-9)}
        self._last_t, self._last_step = now, step
        self.run.log_episode(row)
        self.pbar.update(self._pending)
        self._pending = 0
        self.pbar.set_postfix(eps=f"{eps:.3f}", R=f"{row['episode_reward']:.1f}", refresh=False)

    def _on_rollout_start(self) -> None:
        # between two env steps: the previous step's transition, schedule and update are all done
        if self.num_timesteps % self.run.config.eval_every == 0:
            started = time.perf_counter()
            self.run.checkpoint(self.model)
            self._last_t += time.perf_counter() - started  # steps/s counts training time only

    def _on_training_end(self) -> None:
        self.run.checkpoint(self.model)
        self.pbar.update(self._pending)
        self.pbar.close()


class Run:
    """The files of one training run and the checkpoint / evaluation / best-model bookkeeping."""

    def __init__(self, config: DQNConfig, faces, out_dir: Path, resume_step: int | None, progress: bool,
                 real_faces=None, data: dict | None = None):
        self.config, self.out, self.data = config, out_dir, data
        self.log = CsvTable(out_dir / "log.csv", LOG_FIELDS)
        self.table3 = CsvTable(out_dir / "table3.csv", TABLE3_FIELDS)
        tables = [self.log, self.table3]
        protocol: dict[str, Any] = dict(
            splits=("train", "test"), episodes=config.eval_episodes, seed=config.eval_seed, steps=config.eval_steps,
            backend=config.eval_backend or config.backend, reward=config.reward, target=config.target)
        self.scalars = Scalars(out_dir / "tb", purge_step=None if resume_step is None else resume_step + 1)
        self.evals = Evaluations(out_dir, self.table3, self._line, progress, self.scalars, select=config.select_on,
                                 faces=faces, **protocol)
        self.real = None  # the real HPID's rows: printed and kept, never used to pick a checkpoint
        if real_faces is not None:
            table = CsvTable(out_dir / "real_hpid.csv", REAL_FIELDS)
            tables.append(table)
            train_only: dict[str, Any] = {**protocol, "splits": ("train",)}
            self.real = Evaluations(out_dir, table, lambda row: table3_line(row, f"real {int(row['step']):,}"),
                                    progress, select=None, faces=real_faces, **train_only)
        if resume_step is not None:
            for table in tables:
                table.truncate(resume_step)
        self.last_checkpoint = resume_step
        self.evals.say(TABLE3_HEADER)
        for row in self.table3.rows():
            self.evals.say(self._line(row))

    @staticmethod
    def _line(row: dict) -> str:
        return table3_line(row, "Initial" if row["step"] == 0 else None)

    def log_episode(self, row: dict) -> None:
        self.log.append(row)
        self.scalars.add(row, row["step"])

    def checkpoint(self, model) -> None:
        step = model.num_timesteps
        if step == self.last_checkpoint:
            return
        save_checkpoint(model, self.out, self.config.to_dict(), keep=self.config.keep_checkpoints, data=self.data)
        self.last_checkpoint = step
        self._evaluate(model, step)

    def catch_up(self, model) -> None:
        """At (re)start: the step-0 checkpoint, or the evaluation a kill may have cut off."""
        if self.last_checkpoint is None:
            self.checkpoint(model)
        elif not any(r["step"] == self.last_checkpoint for r in self.table3.rows()):
            self._evaluate(model, self.last_checkpoint)
        else:
            net = self._save_weights(model, self.last_checkpoint)
            self.evals.copy_best()
            if self.real is not None and not any(r["step"] == self.last_checkpoint for r in self.real.table.rows()):
                self.real.run(self.last_checkpoint, self._agent(net, self.last_checkpoint))

    def average(self) -> dict | None:
        """With ``config.average``: the trained checkpoints' weights averaged (``weights/average.safetensors``),
        scored as a checkpoint into ``average.csv`` (and the real HPID's ``real_hpid_average.csv``); it becomes
        ``best.safetensors`` when its reward on the select_on split is at least the best checkpoint's (with
        ``config.keep_average``, whatever its reward). Made again
        from the files each time, so a resumed run gives the same one. Returns its row when it became
        ``best.safetensors``, else None."""
        steps = [int(r["step"]) for r in self.table3.rows() if r["step"] > 0]
        if not self.config.average or not steps:
            return None
        path = self.out / "weights" / "average.safetensors"
        net = average_qnets([self.evals.weights_path(s) for s in steps])
        save_qnet(net, path, step="average", steps=",".join(map(str, steps)))
        rows = []
        for evals, name, label in ((self.evals, "average.csv", "average"),
                                   (self.real, "real_hpid_average.csv", "real avg")):
            if evals is None:
                continue
            table = CsvTable(self.out / name, evals.table.fields)
            table.truncate(-1)  # one row, this average's
            scored = Evaluations(self.out, table, partial(table3_line, label=label), evals.progress, select=None,
                                 **evals.protocol)
            rows.append(scored.run(steps[-1], QNetworkAgent(net, rgb01_preprocess, name="D-RL average")))
        key = f"{self.config.select_on}_reward"
        best = self.evals.best_row()
        assert best is not None  # steps holds trained checkpoints
        if rows[0][key] < best[key] and not self.config.keep_average:
            return None
        self.evals.keep_as_best(path)
        return rows[0]

    def _save_weights(self, model, step: int) -> TableINet:
        with torch.random.fork_rng(devices=[]):  # the copy's construction draws initial weights: not the run's
            net = standalone_net(model.q_net.features_extractor, model.q_net.q_net)
        save_qnet(net, self.evals.weights_path(step), step=str(step))
        return net

    @staticmethod
    def _agent(net: TableINet, step: int) -> QNetworkAgent:
        """The evaluation agent: a float32 TableINet copy of the online network, fed RGB / 255."""
        return QNetworkAgent(net, rgb01_preprocess, name=f"D-RL step {step}")

    def _evaluate(self, model, step: int) -> None:
        net = self._save_weights(model, step)
        self.evals.run(step, self._agent(net, step))
        if self.real is not None:
            self.real.run(step, self._agent(net, step))

    def close(self) -> None:
        self.scalars.close()


def _as_json(data: dict) -> dict:
    return json.loads(json.dumps(data))


def _check_resumable(config: DQNConfig, out_dir: Path, checkpoint: Path, data: dict) -> None:
    """Refuse to resume ``out_dir`` from ``checkpoint`` with another config than the one it recorded (only
    RESUMABLE_CHANGES may change, on the command line or in config.json) or on another data set, naming each
    field that differs."""
    path = out_dir / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"cannot resume: no {path} (no run was started in {out_dir})")
    try:
        saved = DQNConfig.from_dict(json.loads(path.read_text()))
    except (ValueError, TypeError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot resume: {path} is not a run's config ({exc})") from None
    state = read_checkpoint(checkpoint)
    recorded = state["config"]
    for what, current in ((f"{path} (edited by hand?)", saved), ("this command's config", config)):
        mine = _as_json(current.to_dict())
        changed = [d for d in differences(recorded, {k: v for k, v in mine.items() if k in recorded})
                   if d.split(":")[0] not in RESUMABLE_CHANGES]
        if changed:
            raise ValueError(f"cannot resume {out_dir}: {what} differs from the config its checkpoint "
                             f"{checkpoint.name} recorded ({'; '.join(changed)}); only "
                             f"{', '.join(RESUMABLE_CHANGES)} may change")
    if state["data"] is None:
        warnings.warn(f"{checkpoint}: written before checkpoints recorded their data set; resuming unchecked",
                      RuntimeWarning, stacklevel=3)
        return
    changed = differences(state["data"], _as_json(data))
    if any(not d.split(":")[0].endswith(".source") for d in changed):
        raise ValueError(f"cannot resume {out_dir} on another data set than the one it was trained on "
                         f"({'; '.join(changed)}): give it the same data (--dataset, --hpid), or start a new run")
    if changed:  # the same images under another name (e.g. the same HPID copied elsewhere)
        warnings.warn(f"resuming {out_dir} on the same images under another name ({'; '.join(changed)})",
                      RuntimeWarning, stacklevel=3)


# what a DQN run writes in its folder (trunk.safetensors, the main job's first stage, is not among them: kept)
RUN_FILES = ("config.json", "data.json", "log.csv", "table3.csv", "real_hpid.csv", "average.csv",
             "real_hpid_average.csv", "best.safetensors")
RUN_FOLDERS = ("checkpoints", "weights", "tb")


def check_new_run(out_dir: Path) -> None:
    """Refuse a folder that holds a run with a checkpoint (resume it, or choose another folder). One that
    stopped before its first checkpoint (Ctrl-C in the first evaluation, a full disk, a bad --init-from) cannot
    be resumed, so what it wrote is removed and the same command starts it again."""
    if list_checkpoints(out_dir):
        raise FileExistsError(f"{out_dir} already holds a run: resume it (--resume) or choose another folder")
    stale = [out_dir / n for n in RUN_FILES if (out_dir / n).exists()]
    stale += [out_dir / n for n in RUN_FOLDERS if (out_dir / n).is_dir()]
    if stale:
        warnings.warn(f"{out_dir} holds a run that stopped before its first checkpoint: starting it again",
                      RuntimeWarning, stacklevel=2)
        for path in stale:
            shutil.rmtree(path) if path.is_dir() else path.unlink()


def train_dqn(config: DQNConfig, faces, out_dir: str | os.PathLike, resume: bool = False,
              progress: bool = True, real_faces=None, new_run_checked: bool = False,
              records: dict[str, dict] | None = None) -> dict:
    """Train (or with ``resume`` continue) a run in ``out_dir``; returns a summary of the run.

    ``real_faces``: the real HPID, evaluated beside ``faces`` at every checkpoint for information (the rows go
    to ``real_hpid.csv``); it never picks the checkpoint. ``new_run_checked``: the caller (a recipe) ran
    :func:`check_new_run` on ``out_dir`` already. ``records``: JSON files (name: content) written beside
    config.json, once the run's inputs are checked (a recipe's ``recipe.json``)."""
    out_dir = Path(out_dir)
    config = config.resolved()
    check_freeze(config)
    data = {"train": faces.fingerprint(), "real": None if real_faces is None else real_faces.fingerprint()}
    if resume:
        if not (out_dir / "config.json").is_file():
            raise FileNotFoundError(f"cannot resume: no {out_dir / 'config.json'} (no run was started in {out_dir})")
        try:
            ckpt = latest_checkpoint(out_dir)
        except FileNotFoundError as exc:
            raise FileNotFoundError(f"{exc}: the run stopped before its first checkpoint; the same command "
                                    "without --resume starts it again") from None
        _check_resumable(config, out_dir, ckpt, data)
    elif not new_run_checked:
        check_new_run(out_dir)
    if config.init_from:
        trunk_tensors(config.init_from)  # a bad file fails before the run folder is written
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in (out_dir / "checkpoints").glob(".tmp-*"):
        shutil.rmtree(stale, ignore_errors=True)  # left by a killed run
    for stale in (out_dir / "weights").glob(".*tmp*"):  # a killed writer's file (atomic_write's, safetensors')
        stale.unlink(missing_ok=True)
    (out_dir / "config.json").write_text(json.dumps(config.to_dict(), indent=1))
    (out_dir / "data.json").write_text(json.dumps(data, indent=1))
    write_records(out_dir, records)

    started = time.perf_counter()
    with torch_threads(config.speed().torch_threads), closing(make_env(config, faces)) as env:
        model = make_model(config, env)
        start_step = None
        if resume:
            state = load_checkpoint(model, ckpt)
            start_step = state["num_timesteps"]
            if state["config"]["total_steps"] != config.total_steps:
                # written by a run with another --total-steps (e.g. stopped there): SB3's schedule, a function
                # of the fraction of the total done, rounds differently; take this run's, as if never stopped
                model._update_current_progress_remaining(start_step, config.total_steps)
                model.exploration_rate = model.exploration_schedule(model._current_progress_remaining)
        run = Run(config, faces, out_dir, start_step, progress, real_faces, data)
        try:
            remaining = max(config.total_steps - model.num_timesteps, 0)
            model.learn(total_timesteps=remaining, callback=TrainingCallback(run, progress),
                        reset_num_timesteps=not resume)
            average = run.average() if model.num_timesteps >= config.total_steps else None
        finally:
            run.close()
        best = run.evals.best_row() if average is None else {**average, "step": None}
        steps_done = model.num_timesteps - (start_step or 0)
        return {"out_dir": str(out_dir), "steps": model.num_timesteps, "episodes": model._episode_num,
                "updates": model._n_updates, "epsilon": model.exploration_rate,
                "table3": run.table3.rows(), "checkpoint": str(latest_checkpoint(out_dir)),
                "best": None if best is None else {"step": None if best["step"] is None else int(best["step"]),
                                                   "select_on": config.select_on,
                                                   "reward": best[f"{config.select_on}_reward"],
                                                   "train_reward": best["train_reward"],
                                                   "path": str(out_dir / "best.safetensors")},
                "seconds": time.perf_counter() - started,
                "steps_per_s": steps_done / max(time.perf_counter() - started, 1e-9),
                "config": config.to_dict()}
