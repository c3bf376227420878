"""The Double DQN of :mod:`.dqn`, made fast on a CPU: the same algorithm, the update kept cheap.

Each speed-up is a flag of :class:`FastDoubleDQN` (DQNConfig's fields of the same names):

- ``bf16``: the conv blocks under bfloat16 autocast (CPUs with AVX512-BF16 / AMX), channels-last;
- ``target_cache``: Q_target(s') of each replay entry kept until the target network next changes;
- with frozen convolutions (:meth:`FastDoubleDQN.freeze`), the conv maps of each entry's next observation are kept
  for the online network's double-Q argmax while the entry lives (the convolutions do not change);
- ``fused``: the update outside autograd with the C++ kernels of :mod:`mjfrontal.accel` (compiled on first use);
- ``td_thread``: the double-Q target on a second thread beside the training forward;
- ``native``: with ``fused`` and ``target_cache``, each update one C++ call (:mod:`mjfrontal.accel.cpp_update`).

Inference always folds batch norm into the convs, and SB3's per-step overheads are cut where they cost more than
the arithmetic (its policy's mode switches and observation checks, the replay buffer's double copy).
"""
from __future__ import annotations

import sys
from concurrent.futures import ThreadPoolExecutor
from typing import cast

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.dqn.policies import CnnPolicy, QNetwork
from torch import nn

from ..accel import cpp_update, kernels
from ..accel.backward import ConvBlocksTraining, DenseTraining
from ..accel.optim import FusedRMSprop
from .dqn import DoubleDQN
from .extractors import FREEZE, flatten_maps, table_i_policy_kwargs
from .fast_extractor import FastTableIExtractor


class FastCnnPolicy(CnnPolicy):
    """SB3's CnnPolicy with a cheap ``set_training_mode``: SB3 calls it several times per step, and
    ``Module.train``'s recursive walk (and ``Module.__setattr__``) costs ~0.1 ms each time on a CPU. Same
    effect on the Q-network. With a fused extractor, greedy actions come from uint8 observations through
    the fused input path instead of SB3's float copy and divide."""

    def set_training_mode(self, mode: bool) -> None:
        if self.training == mode and self.q_net.training == mode:
            return
        if getattr(self, "_q_modules", None) is None:
            self._q_modules = list(self.q_net.modules())
        for module in self._q_modules:
            module.__dict__["training"] = mode  # what Module.train sets, without __setattr__'s checks
        self.__dict__["training"] = mode

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """SB3's predict; for a batch of uint8 images with the native extractor, the greedy actions come
        straight from cpp_update.q_values, without SB3's ~0.15 ms of observation checks and conversions."""
        extractor = _extractor(self.q_net)
        if not (getattr(extractor, "native", False) and isinstance(observation, np.ndarray)
                and observation.dtype == np.uint8 and observation.shape[1:] == self.observation_space.shape
                and observation.ndim == 4):
            return super().predict(observation, state, episode_start, deterministic)
        self.set_training_mode(False)
        q = cpp_update.q_values(torch.from_numpy(observation), self.q_net)
        return q.argmax(dim=1).numpy().reshape(-1), state  # (-1, *shape): a Discrete action space's is ()

    def _predict(self, obs, deterministic: bool = True) -> torch.Tensor:
        extractor = _extractor(self.q_net)
        if not (getattr(extractor, "fused", False) and obs.dtype == torch.uint8):
            return super()._predict(obs, deterministic)
        if extractor.native:  # the same ops, in one C++ call
            return cpp_update.q_values(obs, self.q_net).argmax(dim=1).reshape(-1)
        return self.q_net.q_net(extractor.inference(extractor.prepare(obs))).argmax(dim=1).reshape(-1)


def fast_policy_kwargs() -> dict:
    return table_i_policy_kwargs() | {"features_extractor_class": FastTableIExtractor}


def _extractor(net: QNetwork) -> FastTableIExtractor:
    """A Q-network's extractor: a FastTableIExtractor in the fast DQN (FastDoubleDQN._setup_model checks it)."""
    return cast(FastTableIExtractor, net.features_extractor)


class _TorchThreadPool(ThreadPoolExecutor):
    """One worker thread whose torch intra-op threads follow the submitting thread's at each job: OpenMP
    keeps them per thread, so a long-lived worker would keep the count it started with."""

    def __init__(self):
        super().__init__(1, thread_name_prefix="td-target")

    def submit(self, fn, /, *args, **kwargs):
        threads = torch.get_num_threads()

        def job():
            if torch.get_num_threads() != threads:
                torch.set_num_threads(threads)
            return fn(*args, **kwargs)
        return super().submit(job)


class FastDoubleDQN(DoubleDQN):
    """:class:`DoubleDQN` with its update kept cheap on a CPU; it takes :func:`fast_policy_kwargs`.

    ``bf16``: the conv blocks of both networks run under bfloat16 autocast (CPUs with AVX512-BF16 / AMX);
    dense layers, loss, targets and optimizer state stay float32. Channels-last memory format is always used.
    ``target_cache``: keep Q_target(s') of every replay entry until the target network next changes (or the
    entry is overwritten), so each update evaluates the target network only on entries not seen since.
    It pays when the buffer is not much larger than the target interval (the paper: 500 and 500).
    ``fused``: the update runs outside autograd (:mod:`mjfrontal.accel.backward`, autograd's own formulas,
    the same gradients to the bit) with batch norm, pool and relu as fused kernels; with ``td_thread`` the
    conv weight gradients run on the second thread while the input gradients go down the network.
    ``td_thread``: the next-state evaluation (the double-Q target) runs on a second thread while the main
    thread runs the training forward: they read the same weights, so the target is the same as in order.
    ``native``: with ``fused`` and ``target_cache``, each update is one C++ call (:mod:`mjfrontal.accel.cpp_update`,
    the same ops and kernels to the bit, its own worker thread for ``td_thread``).
    Each flag is True or False: ``DQNConfig.resolved()`` (:mod:`mjfrontal.training.config`) decides
    the automatic ones. ``fused`` or ``native`` asked for where their C++ code does not build is an error naming
    what to install.
    """

    policy_aliases = {**DQN.policy_aliases, "CnnPolicy": FastCnnPolicy}

    def __init__(self, *args, bf16: bool = False, target_cache: bool = False, fused: bool = False,
                 td_thread: bool = False, native: bool = False, augment=None, **kwargs):
        flags = {"bf16": bf16, "target_cache": target_cache, "fused": fused, "td_thread": td_thread, "native": native}
        for name, value in flags.items():
            if not isinstance(value, bool):
                raise ValueError(f"{name} must be True or False, got {value!r} (DQNConfig.resolved() decides the "
                                 "automatic settings)")
        self.bf16, self.target_cache, self.fused, self.native = bf16, target_cache, fused, native
        self.augment = augment  # SVEA: applied to the online estimate's observations only (agents.augment)
        self._td_pool = _TorchThreadPool() if td_thread else None
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        self.policy.to(memory_format=torch.channels_last)  # type: ignore[call-overload]  # torch's stubs omit it
        for net in (self.q_net, self.q_net_target):
            extractor = net.features_extractor
            if not isinstance(extractor, FastTableIExtractor):
                raise ValueError("FastDoubleDQN needs the FastTableIExtractor (fast_policy_kwargs())")
            # both change only where invalidate_caches is called
            extractor.bf16, extractor.fused = self.bf16, self.fused
            extractor.cache_folded = True
        if self.fused:
            kernels.require("fused=True")
        extractor = _extractor(self.q_net)
        self._conv_training = self._dense_training = None
        if self.fused:
            self._conv_training = ConvBlocksTraining(extractor.blocks, extractor.dtype, s2d=True)
            self._dense_training = DenseTraining([*extractor.hidden, *self.q_net.q_net])
        plain_buffer = self._vec_normalize_env is None and not self.replay_buffer.optimize_memory_usage
        if self.native and self.augment is not None:
            raise ValueError("native (the update as one C++ call) does not augment: use native=False with augment")
        if self.native and not (self.fused and self.target_cache and plain_buffer):
            raise ValueError("native needs fused and target_cache, a replay buffer without optimize_memory_usage "
                             "and no VecNormalize")
        if self.native:
            cpp_update.require("native=True")
            cpp_update.check_network(self.q_net, self.q_net_target)
        extractor.native = self.native
        if self.target_cache and self.n_envs != 1:
            raise ValueError("target_cache supports one env")
        if not self.policy.normalize_images:
            raise ValueError("FastDoubleDQN expects uint8 image observations scaled by 1/255 (normalize_images=True)")
        n = self.replay_buffer.buffer_size
        self._tq = torch.zeros(n, int(cast(spaces.Discrete, self.action_space).n))  # SB3's DQN checks it
        self._tq_valid = np.zeros(n, dtype=bool)
        self._maps: torch.Tensor | None = None  # the next observations' conv maps (float32), frozen convolutions only
        self._maps_valid = np.zeros(n, dtype=bool)

    def freeze(self, part: str) -> None:
        """Fix part of the online network (as after a trunk taken from a pose regressor): ``"convolutions"``
        (with their batch norm statistics: the update trains the dense layers) or ``"trunk"`` (the hidden dense
        layers too: it trains the Q head alone). Not with ``fused`` or ``native``."""
        if part not in FREEZE:
            raise ValueError(f"freeze must be one of {FREEZE}, got {part!r}")
        if part != "none" and (self.fused or self.native):
            raise ValueError("a frozen part needs fused=False and native=False")
        extractor = _extractor(self.q_net)
        extractor.features.requires_grad_(part == "none")
        extractor.hidden.requires_grad_(part != "trunk")
        extractor.frozen = part
        self._maps_valid[:] = False
        self._maps = None
        if part != "none":
            shape = cast(spaces.Box, self.observation_space).shape
            with torch.no_grad():
                maps = extractor.conv_maps(extractor.prepare(torch.zeros((1, *shape), dtype=torch.uint8)))
            self._maps = torch.zeros((len(self._maps_valid), *maps.shape[1:]))

    def invalidate_caches(self, online: bool = True, target: bool = True) -> None:
        """Forget what was computed from a network's weights: call after they change (the optimizer step,
        the target copy, a load). The folded inference weights are kept between such changes, and the next
        observations' conv maps while the convolutions are frozen (a load or :meth:`freeze` forgets them)."""
        if target:
            self._tq_valid[:] = False
        for net, flag in ((self.q_net, online), (self.q_net_target, target)):
            if flag:
                _extractor(net).invalidate_folded()

    def _excluded_save_params(self) -> list[str]:
        # a thread pool does not pickle (SB3's save); the conv trainer holds the policy's modules
        return [*super()._excluded_save_params(), "_td_pool", "_conv_training", "_dense_training", "augment"]

    def set_parameters(self, *args, **kwargs) -> None:
        super().set_parameters(*args, **kwargs)
        self.invalidate_caches()
        self._maps_valid[:] = False  # frozen or not, a load changes the convolutions

    def _on_step(self) -> None:
        super()._on_step()
        if self._n_calls % max(self.target_update_interval // self.n_envs, 1) == 0:
            self.invalidate_caches(online=False)  # the target network was just updated

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        pos = replay_buffer.pos
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        self._tq_valid[pos] = False
        self._maps_valid[pos] = False

    def _q_train(self, obs: torch.Tensor) -> torch.Tensor:
        """The online network's training forward on uint8 observations (batch statistics). With ``fused``
        it runs outside autograd (accel.backward) and :meth:`_fused_backward` gives the gradients."""
        extractor = _extractor(self.q_net)
        x = extractor.prepare(obs)
        if self._conv_training is None or self._dense_training is None:  # (both set with fused)
            return self.q_net.q_net(extractor.train_features(x))
        maps = self._conv_training.forward(x)
        return self._dense_training.forward(flatten_maps(maps))

    @torch.no_grad()
    def _fused_backward(self, q_all: torch.Tensor, actions: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """The loss of the fused forward and every parameter's gradient: autograd's backward formulas
        for the Huber loss and the gather, then the dense and conv stacks'."""
        assert self._conv_training is not None and self._dense_training is not None  # fused
        q = q_all.gather(1, actions)
        loss = F.huber_loss(q, target, delta=self.huber_delta)
        grad_q = torch.ops.aten.huber_loss_backward(torch.ones_like(loss), q, target, 1, self.huber_delta)  # 1: mean
        grad = self._dense_training.backward(torch.zeros_like(q_all).scatter_add_(1, actions, grad_q))
        shape = self._conv_training.saved_shape
        assert shape is not None  # the fused forward's
        n, c, h, w = shape
        self._conv_training.backward(grad.reshape(n, h, w, c).permute(0, 3, 1, 2), pool=self._td_pool)
        return loss

    @torch.no_grad()
    def _q_eval(self, net, obs: torch.Tensor, folded: list | None = None) -> torch.Tensor:
        """``net``'s inference forward on uint8 observations (running statistics, whatever the mode)."""
        extractor = _extractor(net)
        return net.q_net(extractor.inference(extractor.prepare(obs), folded))

    def _sample(self, inds: np.ndarray):
        """``ReplayBuffer._get_samples(inds)`` (the same draws and values) without copying the images twice."""
        buffer = self.replay_buffer
        if self._vec_normalize_env is not None or buffer.optimize_memory_usage:
            return buffer._get_samples(inds, env=self._vec_normalize_env)
        envs = np.random.randint(0, high=buffer.n_envs, size=(len(inds),))
        dones = buffer.dones[inds, envs] * (1 - buffer.timeouts[inds, envs])
        return ReplayBufferSamples(
            torch.from_numpy(buffer.observations[inds, envs]), torch.from_numpy(buffer.actions[inds, envs]),
            torch.from_numpy(buffer.next_observations[inds, envs]), torch.from_numpy(dones.reshape(-1, 1)),
            torch.from_numpy(buffer.rewards[inds, envs].reshape(-1, 1)))

    @torch.no_grad()
    def _cached_target_q(self, inds: np.ndarray) -> torch.Tensor:
        missing = np.unique(inds[~self._tq_valid[inds]])
        if missing.size:
            next_obs = torch.from_numpy(self.replay_buffer.next_observations[missing, 0])
            self._tq[missing] = self._q_eval(self.q_net_target, next_obs).float()
            self._tq_valid[missing] = True
        return self._tq[inds]

    @torch.no_grad()
    def _cached_next_maps(self, inds: np.ndarray) -> torch.Tensor:
        """The online network's conv maps of the entries' next observations (frozen convolutions only: they
        change with a load alone), each computed when first sampled and kept until the entry is overwritten."""
        assert self._maps is not None  # made by freeze
        missing = np.unique(inds[~self._maps_valid[inds]])
        if missing.size:
            extractor = _extractor(self.q_net)
            next_obs = torch.from_numpy(self.replay_buffer.next_observations[missing, 0])
            self._maps[missing] = extractor.conv_maps(extractor.prepare(next_obs)).float()  # the dense input's dtype
            self._maps_valid[missing] = True
        return self._maps[inds]

    @torch.no_grad()
    def td_target(self, next_obs: torch.Tensor, rewards: torch.Tensor, dones: torch.Tensor,
                  next_q_target: torch.Tensor | None = None, folded: list | None = None,
                  next_maps: torch.Tensor | None = None) -> torch.Tensor:
        """DoubleDQN's target; ``folded``: the online network's folded inference weights, when taken
        earlier (see ``td_thread``); ``next_maps``: the online network's conv maps of ``next_obs``, when kept."""
        if next_maps is not None:
            next_q = self.q_net.q_net(_extractor(self.q_net)._dense(next_maps))
        else:
            next_q = self._q_eval(self.q_net, next_obs, folded)
        next_actions = next_q.argmax(dim=1, keepdim=True)
        if next_q_target is None:
            next_q_target = self._q_eval(self.q_net_target, next_obs)
        return self._bootstrap(rewards, dones, next_q_target, next_actions)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        if self._td_pool is None or self.native:  # (the C++ update's worker needs no GIL)
            return self._train(gradient_steps, batch_size)
        # Both threads run short torch ops that drop the GIL only inside their kernels: with Python's
        # default 5 ms switch interval the waiting thread stalls, and the overlap is lost.
        saved = sys.getswitchinterval()
        sys.setswitchinterval(1e-5)
        try:
            return self._train(gradient_steps, batch_size)
        finally:
            sys.setswitchinterval(saved)

    def _td_job(self, inds: np.ndarray, batch, folded: list | None) -> torch.Tensor:
        cached = self._cached_target_q(inds) if self.target_cache else None
        if _extractor(self.q_net).frozen != "none":
            return self.td_target(batch.next_observations, batch.rewards, batch.dones, cached,
                                  next_maps=self._cached_next_maps(inds))
        if folded is None:
            folded = _extractor(self.q_net).folded_weights(s2d=self.fused)
        return self.td_target(batch.next_observations, batch.rewards, batch.dones, cached, folded)

    def _train(self, gradient_steps: int, batch_size: int) -> None:
        self._update_learning_rate(self.policy.optimizer)
        buffer = self.replay_buffer
        for _ in range(gradient_steps):
            # the draw BaseBuffer.sample makes, keeping the indices for the target cache
            inds = np.random.randint(0, buffer.buffer_size if buffer.full else buffer.pos, size=batch_size)
            if self.native:
                self.policy.set_training_mode(True)
                self.policy.optimizer.zero_grad(set_to_none=True)
                if not self._native_update(inds, step=not np.isfinite(self.max_grad_norm)):
                    self._step_optimizer()
                self.invalidate_caches(target=False)
                continue
            batch = self._sample(inds)
            # The target needs the online network's inference weights as they are before this update's
            # training forward moves its running statistics. The fused forward leaves them for
            # commit_running_stats, so the target job folds them itself; otherwise fold them now.
            folded = None if self.fused else _extractor(self.q_net).folded_weights()
            if self._td_pool is not None:  # on another thread, the target is then the same as in order
                pending = self._td_pool.submit(self._td_job, inds, batch, folded)
            else:
                target = self._td_job(inds, batch, folded)
            self.policy.set_training_mode(True)
            q_all = self._q_train(batch.observations if self.augment is None else self.augment(batch.observations))
            if self._td_pool is not None:
                target = pending.result()
            self.policy.optimizer.zero_grad(set_to_none=True)
            if self.fused:
                assert self._conv_training is not None  # made with fused
                self._conv_training.commit_running_stats()
                loss = self._fused_backward(q_all, batch.actions.long(), target)
            else:
                loss = F.huber_loss(q_all.gather(1, batch.actions.long()), target, delta=self.huber_delta)
                loss.backward()
            self._step_optimizer()
            self.invalidate_caches(target=False)
            self._record(loss, q_all)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    @torch.no_grad()
    def _native_update(self, inds: np.ndarray, step: bool) -> bool:
        """This loop's update of the replay entries ``inds`` (the batch _sample would give, read from the
        buffer there) to the gradients, in one C++ call (see ``native``); with ``step``, the optimizer step
        too where FusedRMSprop's kernel would take it (then True)."""
        buffer = self.replay_buffer
        np.random.randint(0, high=buffer.n_envs, size=(len(inds),))  # _sample's draw of envs (one env here)
        dones = buffer.dones[inds, 0] * (1 - buffer.timeouts[inds, 0])
        missing = np.unique(inds[~self._tq_valid[inds]])
        target = []
        if missing.size:  # the cache's missing entries are evaluated there with the target's folded weights
            target = [t for pair in _extractor(self.q_net_target).folded_weights(s2d=True) for t in pair]
            target += cpp_update.dense_parameters(self.q_net_target)
        bn = cast(nn.BatchNorm2d, _extractor(self.q_net).blocks[0][1])
        momentum = bn.momentum
        assert momentum is not None  # make_model sets the config's
        params = cpp_update.trained_parameters(self.q_net)
        optimizer = self.policy.optimizer
        state = optimizer.kernel_state(params) if step and isinstance(optimizer, FusedRMSprop) else None
        args = cpp_update.UpdateArgs(
            observations=torch.from_numpy(buffer.observations[:, 0]),
            next_observations=torch.from_numpy(buffer.next_observations[:, 0]),
            actions=torch.from_numpy(buffer.actions[inds, 0]).long(),
            rewards=torch.from_numpy(buffer.rewards[inds, 0].reshape(-1, 1)),
            dones=torch.from_numpy(dones.reshape(-1, 1)), inds=torch.from_numpy(inds),
            missing=torch.from_numpy(missing), tq=self._tq, online=cpp_update.online_tensors(self.q_net),
            target=target, stats=self._stats, gamma=self.gamma, huber_delta=self.huber_delta, bn_eps=bn.eps,
            bn_momentum=momentum, conv_bf16=self.bf16, threaded=self._td_pool is not None)
        if state is not None:
            args.square_avgs, args.steps, args.lr, args.alpha, args.rms_eps = state
        loss, *grads = cpp_update.dqn_update(args)
        self._tq_valid[missing] = True
        for param, grad in zip(params, grads, strict=True):
            param.grad = grad
        return state is not None
