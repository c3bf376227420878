"""Full training checkpoints without pickle: everything a resumed run needs to go on as if never stopped.

A checkpoint is a folder ``checkpoints/step_XXXXXXX`` holding
  model.safetensors       q_net.* and q_net_target.* state dicts
  optimizer.safetensors   the optimizer's per-parameter state (RMSprop: square_avg, step)
  replay.npz              the replay buffer's filled entries, pos and full; the target-value cache and its
                          validity (DoubleDQN's target_cache) of those entries; numpy's global RNG keys; torch's
                          RNG state
  state.json              step counters, exploration rate, the other RNG states, the env's start pose, config,
                          the data sets' fingerprints (``FaceSet.fingerprint``); each field checked on resume
  meta.json               the size and SHA-256 of each of those files (``data.cache.seal``), checked on resume:
                          a damaged file is a CheckpointError naming it (checkpoints written before it had
                          none, and state.json says so: they resume unchecked)
It is written into a temporary folder and renamed into place, and an old one is renamed away before it is
deleted, so a folder with its final name is complete.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import warnings
import zipfile
from pathlib import Path
from typing import cast

import numpy as np
import torch
from safetensors.torch import save_file

from ..agents.weights import check_finite, check_tensors, load_tensors
from ..data.cache import META, CacheDamaged, check, seal
from ..files import follow_umask

VERSION = 1
FILES = ("model.safetensors", "optimizer.safetensors", "replay.npz", "state.json")
BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
# DoubleDQN's Q_target(s') of each replay entry and whether it is still valid, and with frozen convolutions the
# next observation's conv maps. Saved, not recomputed: each value was computed in the batch of entries missing
# at its update, and a conv's result depends on its batch's size.
CACHE_ARRAYS = {"target_q": "_tq", "target_q_valid": "_tq_valid",
                "next_maps": "_maps", "next_maps_valid": "_maps_valid"}
PREFIX = "step_"


class CheckpointError(ValueError):
    """A checkpoint folder that cannot be resumed from."""


def checkpoint_root(out_dir: str | os.PathLike) -> Path:
    return Path(out_dir) / "checkpoints"


def list_checkpoints(out_dir: str | os.PathLike) -> list[Path]:
    """Complete checkpoint folders, oldest first (temporary folders start with '.' and are left out)."""
    root = checkpoint_root(out_dir)
    if not root.is_dir():
        return []
    found = [p for p in root.iterdir() if p.is_dir() and p.name.startswith(PREFIX) and p.name[len(PREFIX):].isdigit()]
    return sorted(found, key=lambda p: int(p.name[len(PREFIX):]))


def latest_checkpoint(out_dir: str | os.PathLike) -> Path:
    found = list_checkpoints(out_dir)
    if not found:
        raise FileNotFoundError(f"no checkpoint to resume from in {checkpoint_root(out_dir)}")
    return found[-1]


def differences(recorded: dict, current: dict, prefix: str = "") -> list[str]:
    """Each field (nested ones as ``data.crops_sha256``) whose value differs, as 'field: recorded -> current'."""
    out = []
    for key in sorted(set(recorded) | set(current), key=str):
        was, now = recorded.get(key), current.get(key)
        if isinstance(was, dict) and isinstance(now, dict):
            out += differences(was, now, f"{prefix}{key}.")
        elif was != now:
            out.append(f"{prefix}{key}: {was!r} -> {now!r}")
    return out


def _base_env(model):
    return model.get_env().unwrapped.envs[0].unwrapped


def _optimizer_tensors(optimizer: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    return {f"{i}.{name}": value.detach().contiguous().clone()
            for i, state in optimizer.state_dict()["state"].items() for name, value in state.items()
            if torch.is_tensor(value)}


def _as_numpy(value) -> np.ndarray:
    return value.numpy() if torch.is_tensor(value) else np.asarray(value)


def _write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(data, indent=1))


def save_checkpoint(model, out_dir: str | os.PathLike, config: dict, keep: int = 2, data: dict | None = None) -> Path:
    """Checkpoint ``model`` (a DoubleDQN between two env steps) under ``out_dir``; keep the newest ``keep``.
    ``config``: the run's config; ``data``: its data sets' fingerprints (``FaceSet.fingerprint``), checked on
    resume."""
    final = checkpoint_root(out_dir) / f"{PREFIX}{model.num_timesteps:07d}"
    tmp = new_folder(final)

    nets = {f"q_net.{k}": v for k, v in model.q_net.state_dict().items()}
    nets |= {f"q_net_target.{k}": v for k, v in model.q_net_target.state_dict().items()}
    save_file({k: v.detach().contiguous().clone() for k, v in nets.items()}, str(tmp / "model.safetensors"))
    save_file(_optimizer_tensors(model.policy.optimizer), str(tmp / "optimizer.safetensors"))

    buffer = model.replay_buffer
    np_state = cast(tuple, np.random.get_state(legacy=True))  # legacy: ("MT19937", keys, pos, has_gauss, gauss)
    # only the filled entries: the rest are zeros, never sampled (an early checkpoint of a large buffer is small)
    n = _filled(buffer.buffer_size, buffer.pos, buffer.full)
    arrays = {name: getattr(buffer, name)[:n] for name in BUFFER_ARRAYS}
    arrays |= {"pos": np.asarray(buffer.pos), "full": np.asarray(buffer.full),
               "np_global_keys": np_state[1], "torch_rng": torch.get_rng_state().numpy()}
    arrays |= {name: _as_numpy(getattr(model, attr))[:n] for name, attr in CACHE_ARRAYS.items()
               if getattr(model, attr, None) is not None}
    np.savez(tmp / "replay.npz", **arrays)

    env = _base_env(model)
    state = {
        "version": VERSION, "step": model.num_timesteps,
        "num_timesteps": model.num_timesteps, "n_updates": model._n_updates, "n_calls": model._n_calls,
        "episodes": model._episode_num, "exploration_rate": model.exploration_rate,
        "progress_remaining": model._current_progress_remaining,
        "train_stats": model._stats.tolist() if hasattr(model, "_stats") else None,  # the episode's so far
        "np_global": {"pos": int(np_state[2]), "has_gauss": int(np_state[3]), "cached_gaussian": float(np_state[4])},
        "env_rng": env.np_random.bit_generator.state,
        "action_space_rng": model.action_space.np_random.bit_generator.state,
        # at an episode boundary the next episode has already started: resuming restarts that same one
        "env_start": ({"series": env.series, "tilt": env.drone_tilt, "pan": env.drone_pan} if env.steps == 0 else None),
        "optimizer": {"class": type(model.policy.optimizer).__name__,
                      "param_groups": [{k: v for k, v in g.items() if k != "params"}
                                       for g in model.policy.optimizer.state_dict()["param_groups"]]},
        "config": config,
        "data": data,
        "sealed": True,  # meta.json records every file's checksum
    }
    _write_json(tmp / "state.json", state)
    commit_folder(tmp, final, {"checkpoint": VERSION})
    for old in list_checkpoints(out_dir)[:-keep]:
        shutil.rmtree(_hide(old), ignore_errors=True)
    return final


def new_folder(final: Path) -> Path:
    """An empty temporary folder beside ``final`` to write a checkpoint in (its name starts with '.')."""
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".tmp-{final.name}-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    return tmp


def commit_folder(tmp: Path, final: Path, meta: dict) -> None:
    """Seal the complete folder ``tmp`` (meta.json: ``meta`` and each file's size and SHA-256), fsync it and
    rename it to ``final``, replacing a folder of that name, so a folder under its final name is complete."""
    seal(tmp, meta)
    for path in tmp.iterdir():
        with open(path, "rb") as f:
            os.fsync(f.fileno())
    follow_umask(tmp)  # safetensors writes 0600: the user's umask instead
    replaced = _hide(final) if final.exists() else None
    os.rename(tmp, final)
    if replaced is not None:
        shutil.rmtree(replaced, ignore_errors=True)


def _hide(folder: Path) -> Path:
    """Rename a checkpoint folder out of the listing before it is deleted: a kill during the deletion must not
    leave a half-deleted folder under a checkpoint's name (train_dqn removes the leftover at its next start)."""
    hidden = folder.with_name(f".tmp-old-{folder.name}-{os.getpid()}")
    shutil.rmtree(hidden, ignore_errors=True)
    os.rename(folder, hidden)
    return hidden


def _require_files(path: Path) -> None:
    missing = [name for name in FILES if not (path / name).is_file()]
    if missing:
        raise CheckpointError(f"checkpoint {path} is incomplete: missing {', '.join(missing)}")


def read_state(path: str | os.PathLike) -> dict:
    path = Path(path)
    _require_files(path)
    try:
        state = json.loads((path / "state.json").read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"{path / 'state.json'}: not valid JSON ({exc})") from exc
    if not isinstance(state, dict) or state.get("version") != VERSION:
        raise CheckpointError(f"{path / 'state.json'}: checkpoint version "
                              f"{state.get('version') if isinstance(state, dict) else None!r}, expected {VERSION}")
    bad = [f"{name}={state.get(name)!r} (expected {what})" for name, (ok, what) in STATE_FIELDS.items()
           if not ok(state.get(name))]
    if bad:
        raise CheckpointError(f"{path / 'state.json'}: {', '.join(bad)}")
    return state


def _count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _fields(v, **checks) -> bool:
    return isinstance(v, dict) and all(ok(v.get(name)) for name, ok in checks.items())


# what a resume reads of state.json (RNG states are checked as they are set)
STATE_FIELDS = {
    **{name: (_count, "a count") for name in ("step", "num_timesteps", "n_updates", "n_calls", "episodes")},
    **{name: (_finite, "a finite number") for name in ("exploration_rate", "progress_remaining")},
    "train_stats": (lambda v: v is None or (isinstance(v, list) and all(map(_finite, v))),
                    "null or a list of finite numbers"),
    "np_global": (lambda v: _fields(v, pos=_count, has_gauss=_count, cached_gaussian=_finite),
                  "pos, has_gauss and cached_gaussian"),
    "env_rng": (lambda v: isinstance(v, dict), "a numpy bit generator's state"),
    "action_space_rng": (lambda v: isinstance(v, dict), "a numpy bit generator's state"),
    "env_start": (lambda v: v is None or _fields(v, series=_count, tilt=_finite, pan=_finite),
                  "null or series, tilt and pan"),
    "config": (lambda v: isinstance(v, dict), "the run's config"),
    "data": (lambda v: v is None or isinstance(v, dict), "null or the data sets' fingerprints"),
}


def read_checkpoint(path: str | os.PathLike) -> dict:
    """The state.json of the checkpoint ``path``, its files checked against meta.json and its fields against
    what a resume reads; a :class:`CheckpointError` naming the file otherwise, offering the newest earlier
    checkpoint that is intact."""
    path = Path(path)
    try:
        return _read_verified(path)
    except CheckpointError as exc:
        raise CheckpointError(f"{exc}{_offer_earlier(path)}") from None


def _read_verified(path: Path) -> dict:
    _require_files(path)
    verify_checkpoint(path)
    return read_state(path)


def _offer_earlier(path: Path) -> str:
    older = [p for p in list_checkpoints(path.parent.parent) if p.name < path.name]  # (step_ + 7 digits)
    intact = [p for p in older if _intact(p)]
    return f"; {intact[-1]} is intact: move {path} away to resume from it" if intact else ""


def _load_tensors(path: Path) -> dict[str, torch.Tensor]:
    """Every tensor of a checkpoint's safetensors file, all finite: a NaN weight or optimizer state would
    make every later update NaN, and the resumed run would go on unnoticed."""
    return load_tensors(path, CheckpointError)


def _check_replay(arrays: dict, path: Path) -> None:
    """Refuse the replay.npz values a resumed run would learn from that no run can have written: a non-finite
    reward, done or timeout, or a non-finite value in a valid entry of the target cache. An invalid entry
    keeps whatever Q_target(s') it held (zeros, or a value of an older target network) and is computed again
    before it is read, so its value is not checked; the same for the next observations' conv maps."""
    check_finite({name: arrays[name] for name in BUFFER_ARRAYS if name in arrays}, path, CheckpointError)
    for values, mask in (("target_q", "target_q_valid"), ("next_maps", "next_maps_valid")):
        q, valid = arrays.get(values), arrays.get(mask)
        # (a mask that does not fit the cache is named by _restore_cache)
        if q is not None and valid is not None and valid.dtype == bool and valid.shape == q.shape[:1]:
            check_finite({f"{values}[{mask}]": q[valid]}, path, CheckpointError)


def _filled(capacity: int, pos, full) -> int:
    return capacity if bool(full) else int(pos)


def _fill(mine: np.ndarray, saved: np.ndarray, n: int) -> bool:
    """Copy a saved array of n filled entries (or of the whole capacity, as earlier checkpoints held it)
    into ``mine``, zeroing the rest; False when it does not fit."""
    if saved.dtype != mine.dtype or saved.shape[1:] != mine.shape[1:] or len(saved) not in (n, len(mine)):
        return False
    mine[:len(saved)] = saved
    mine[len(saved):] = 0
    return True


def _restore_cache(model, arrays: dict, path: Path) -> None:
    for name, attr in CACHE_ARRAYS.items():
        if getattr(model, attr, None) is None or name not in arrays:
            continue  # (a checkpoint from before the cache was saved: it starts empty, recomputed, not to the bit)
        mine = _as_numpy(getattr(model, attr))
        n = _filled(len(mine), arrays["pos"], arrays["full"])
        if not _fill(mine, arrays[name], n):
            raise CheckpointError(f"{path}: {name} is {arrays[name].shape} {arrays[name].dtype}, the model's "
                                  f"cache holds {n} filled entries of {mine.shape[1:]} {mine.dtype}")


def load_checkpoint(model, path: str | os.PathLike) -> dict:
    """Restore ``model`` (built from the same config) from the checkpoint folder ``path``; returns its state.
    Anything that cannot be restored is a :class:`CheckpointError` naming the file (see
    :func:`read_checkpoint`), offering the newest earlier checkpoint that is intact.

    The env starts a new episode: the one the uninterrupted run had just started when the checkpoint fell
    on an episode boundary, else a fresh one.
    """
    path = Path(path)
    try:
        return _load(model, path)
    except CheckpointError as exc:
        raise CheckpointError(f"{exc}{_offer_earlier(path)}") from None


def _load(model, path: Path) -> dict:
    state = _read_verified(path)
    _restore_networks(model, path / "model.safetensors")
    _restore_optimizer(model.policy.optimizer, path / "optimizer.safetensors")
    arrays = _read_replay(path / "replay.npz")
    _restore_buffer(model.replay_buffer, arrays, path / "replay.npz")
    _restore_counters(model, state)
    if hasattr(model, "invalidate_caches"):
        model.invalidate_caches()  # the folded weights are recomputed from the loaded ones, to the bit
    _restore_cache(model, arrays, path / "replay.npz")
    if state["train_stats"] is not None:
        if len(state["train_stats"]) != model._stats.numel():
            raise CheckpointError(f"{path / 'state.json'}: train_stats holds {len(state['train_stats'])} numbers, "
                                  f"expected {model._stats.numel()}")
        model._stats[:] = torch.tensor(state["train_stats"])
    _restart_episode(model, state, path)
    _restore_rngs(model, state, arrays, path)  # last: the env's reset spends the seed the model set
    return state


def verify_checkpoint(path: Path) -> None:
    """Refuse a checkpoint whose files are not the bytes its meta.json recorded (flipped, truncated, edited,
    added or removed), naming the file."""
    if not (path / META).exists() and not read_state(path).get("sealed"):
        return  # written before checkpoints recorded their checksums
    try:
        check(path, expect=FILES)
    except CacheDamaged as exc:
        raise CheckpointError(f"damaged checkpoint: {exc}") from None


def _intact(path: Path) -> bool:
    try:
        return check(path, expect=FILES) is not None and read_state(path) is not None
    except (CacheDamaged, CheckpointError):
        return False


def _restore_networks(model, file: Path) -> None:
    nets = _load_tensors(file)
    pairs = (("q_net", model.q_net), ("q_net_target", model.q_net_target))
    expected = {f"{name}.{k}": v for name, net in pairs for k, v in net.state_dict().items()}
    check_tensors(nets, expected, file, CheckpointError, what="the configured networks")
    try:
        for name, net in pairs:
            net.load_state_dict({k[len(name) + 1:]: v for k, v in nets.items() if k.startswith(name + ".")})
    except RuntimeError as exc:
        raise CheckpointError(f"{file}: does not fit the network ({exc})") from exc


def _restore_optimizer(opt: torch.optim.Optimizer, file: Path) -> None:
    per_param: dict[int, dict] = {}
    for key, value in _load_tensors(file).items():
        index, name = key.split(".", 1)
        per_param.setdefault(int(index), {})[name] = value
    try:
        opt.load_state_dict({"state": per_param, "param_groups": opt.state_dict()["param_groups"]})
    except (ValueError, KeyError) as exc:
        raise CheckpointError(f"{file}: does not fit the optimizer ({exc})") from exc


def _read_replay(file: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(file, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise CheckpointError(f"{file}: unreadable ({exc})") from exc
    _check_replay(arrays, file)
    return arrays


def _restore_buffer(buffer, arrays: dict, file: Path) -> None:
    for name in ("pos", "full"):
        if name not in arrays or arrays[name].shape != ():
            raise CheckpointError(f"{file}: {name} must be one number, got "
                                  f"{arrays[name].shape if name in arrays else 'nothing'}")
    pos, full = int(arrays["pos"]), bool(arrays["full"])
    if not 0 <= pos < buffer.buffer_size:
        raise CheckpointError(f"{file}: pos is {pos}, the configured buffer holds {buffer.buffer_size} entries")
    n = _filled(buffer.buffer_size, pos, full)
    for name in BUFFER_ARRAYS:
        mine = getattr(buffer, name)
        if name not in arrays or not _fill(mine, arrays[name], n):
            got = f"{arrays[name].shape} {arrays[name].dtype}" if name in arrays else "nothing"
            raise CheckpointError(f"{file}: {name} is {got}, the configured buffer holds {n} filled entries of "
                                  f"{mine.shape[1:]} {mine.dtype}")
    buffer.pos, buffer.full = pos, full


def _restore_counters(model, state: dict) -> None:
    model.num_timesteps = state["num_timesteps"]
    model._n_updates, model._n_calls = state["n_updates"], state["n_calls"]
    model._episode_num = state["episodes"]
    model.exploration_rate = state["exploration_rate"]
    model._current_progress_remaining = state["progress_remaining"]


def _restart_episode(model, state: dict, path: Path) -> None:
    vec = model.get_env()
    if state["env_start"] is not None:
        vec.set_options(state["env_start"])
    else:
        warnings.warn(f"{path}: step {state['num_timesteps']} is inside an episode; the resumed run starts a new "
                      "one, so it will not repeat the uninterrupted run bit for bit (checkpoints fall on episode "
                      "boundaries when --eval-every is a multiple of the episode length)", stacklevel=4)
    try:
        model._last_obs = vec.reset()  # uses (and spends) the seed the model set; the RNG states come after
    except ValueError as exc:  # a start off the grid or of another set's series
        raise CheckpointError(f"{path / 'state.json'}: env_start {state['env_start']} ({exc})") from None
    model._last_episode_starts = np.ones((vec.num_envs,), dtype=bool)


def _restore_rngs(model, state: dict, arrays: dict, path: Path) -> None:
    g = state["np_global"]
    for file, name, restore in (
            ("replay.npz", "np_global_keys", lambda: np.random.set_state(
                ("MT19937", arrays["np_global_keys"], g["pos"], g["has_gauss"], g["cached_gaussian"]))),
            ("replay.npz", "torch_rng", lambda: torch.set_rng_state(torch.from_numpy(arrays["torch_rng"]))),
            ("state.json", "env_rng", lambda: setattr(_base_env(model).np_random.bit_generator, "state",
                                                      state["env_rng"])),
            ("state.json", "action_space_rng", lambda: setattr(model.action_space.np_random.bit_generator, "state",
                                                               state["action_space_rng"]))):
        try:
            restore()
        except (KeyError, ValueError, TypeError, RuntimeError) as exc:
            raise CheckpointError(f"{path / file}: {name} is not a random-number state ({type(exc).__name__}: "
                                  f"{exc})") from None
