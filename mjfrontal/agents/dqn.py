"""Double DQN on stable-baselines3 with the Table I network, as keras-rl's DQNAgent trained the authors' agent.

keras-rl's defaults make its DQN a Double DQN: the online network picks the next action, the target network
values it. Both next-state evaluations run the networks in inference mode (keras-rl's ``predict_on_batch``),
the update itself in training mode, so batch norm behaves as it did for the authors.

This is the algorithm alone, in torch. :mod:`.fast_dqn` subclasses it with what makes it fast on a CPU
(bf16, the target-value cache, the fused kernels of :mod:`mjfrontal.accel`, a second thread, the update as
one C++ call); the training pipeline runs that one.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import ReplayBuffer
from torch import nn


class DoubleDQN(DQN):
    """SB3's DQN with the double-Q target and keras-rl's loss.

    ``huber_delta``: the Huber loss threshold (keras-rl's ``delta_clip``). ``max_grad_norm=inf`` turns
    gradient clipping off. ``pop_train_stats()`` gives the mean loss and mean Q (keras-rl's ``mean_q``: the
    batch mean of max_a Q(s, a) of the training forward) over the updates since the last call.
    """

    replay_buffer: ReplayBuffer  # made by _setup_model, before any use

    def __init__(self, *args, huber_delta: float = 1.0, **kwargs):
        self.huber_delta = huber_delta
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        self._stats = torch.zeros(3)  # loss sum, mean-Q sum, updates

    @torch.no_grad()
    def _q_eval(self, net, obs: torch.Tensor) -> torch.Tensor:
        """``net``'s Q-values in inference mode (batch norm's running statistics), whatever its mode."""
        training = net.training
        net.set_training_mode(False)
        try:
            return net(obs)
        finally:
            net.set_training_mode(training)

    @torch.no_grad()
    def td_target(self, next_obs: torch.Tensor, rewards: torch.Tensor, dones: torch.Tensor,
                  next_q_target: torch.Tensor | None = None) -> torch.Tensor:
        """r + gamma (1 - done) Q_target(s', argmax_a Q_online(s', a)), both networks in inference mode.

        ``next_q_target``: Q_target(s', .) when already known."""
        next_actions = self._q_eval(self.q_net, next_obs).argmax(dim=1, keepdim=True)
        if next_q_target is None:
            next_q_target = self._q_eval(self.q_net_target, next_obs)
        return self._bootstrap(rewards, dones, next_q_target, next_actions)

    def _bootstrap(self, rewards, dones, next_q_target, next_actions) -> torch.Tensor:
        return rewards + (1 - dones) * self.gamma * next_q_target.float().gather(1, next_actions)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self._update_learning_rate(self.policy.optimizer)
        for _ in range(gradient_steps):
            batch = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            target = self.td_target(batch.next_observations, batch.rewards, batch.dones)
            self.policy.set_training_mode(True)
            q_all = self.q_net(batch.observations)
            loss = F.huber_loss(q_all.gather(1, batch.actions.long()), target, delta=self.huber_delta)
            self.policy.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self._step_optimizer()
            self._record(loss, q_all)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    def _step_optimizer(self) -> None:
        if np.isfinite(self.max_grad_norm):
            nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
        self.policy.optimizer.step()

    @torch.no_grad()
    def _record(self, loss: torch.Tensor, q_all: torch.Tensor) -> None:
        self._stats += torch.stack([loss.detach(), q_all.detach().max(dim=1).values.mean(), torch.ones(())])

    def pop_train_stats(self) -> dict[str, float]:
        """{"loss", "mean_q", "updates"} since the last call (NaN means when there was no update)."""
        loss, mean_q, n = self._stats.tolist()
        self._stats.zero_()
        return {"loss": loss / n if n else float("nan"), "mean_q": mean_q / n if n else float("nan"),
                "updates": int(n)}
