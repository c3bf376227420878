"""Double DQN on stable-baselines3 with the Table I network, as keras-rl's DQNAgent trained the authors' agent.

keras-rl's defaults make its DQN a Double DQN: the online network picks the next action, the target network
values it. Both next-state evaluations run the networks in inference mode (keras-rl's ``predict_on_batch``),
the update itself in training mode, so batch norm behaves as it did for the authors.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.dqn.policies import CnnPolicy
from torch import nn

from .network import TableINet


class TableIExtractor(BaseFeaturesExtractor):
    """Table I up to its 64-unit layer; SB3's Q head (``net_arch=[]``) adds the final dense 5.

    ``bf16``: the conv blocks run under bfloat16 autocast, channels-last; the dense layers stay float32 so
    Q-values (up to ~20) keep their precision. Each block computes relu(pool(bn(conv))): relu and max-pool
    commute exactly (values and gradients), and pooling first leaves relu a quarter of the elements.
    In inference (eval mode, no grad) batch norm is folded into the conv and the pool is two elementwise
    maxima, which on a CPU beats max_pool2d; same function, float rounding aside.
    """

    def __init__(self, observation_space: spaces.Box):
        super().__init__(observation_space, features_dim=64)
        net = TableINet()
        self.features, self.hidden = net.features, net.head[:-1]
        self.blocks = [self.features[i:i + 4] for i in range(0, len(self.features), 4)]
        self.bf16 = False

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.contiguous(memory_format=torch.channels_last)
        inference = not (self.training or torch.is_grad_enabled())
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
            for conv, bn, relu, pool in self.blocks:
                if inference:
                    x = relu(_max_pool_2x2(_conv_bn_eval(conv, bn, x)))
                else:
                    x = relu(pool(bn(conv(x))))
        return self.hidden(x.float().permute(0, 2, 3, 1).flatten(1))


def _conv_bn_eval(conv: nn.Conv2d, bn: nn.BatchNorm2d, x: torch.Tensor) -> torch.Tensor:
    """bn(conv(x)) with batch norm's running statistics folded into the conv weights."""
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    weight = conv.weight * scale.reshape(-1, 1, 1, 1)
    return F.conv2d(x, weight, (conv.bias - bn.running_mean) * scale + bn.bias, conv.stride)


def _max_pool_2x2(x: torch.Tensor) -> torch.Tensor:
    """max_pool2d(x, 2) (odd sizes floored) of a channels-last map, as two elementwise maxima."""
    n, c, h, w = x.shape
    v = x.permute(0, 2, 3, 1)[:, :h // 2 * 2, :w // 2 * 2].contiguous()  # NHWC
    v = v.reshape(n, h // 2, 2, w // 2, 2 * c)
    v = torch.maximum(v[:, :, 0], v[:, :, 1]).reshape(n, h // 2, w // 2, 2, c)
    return torch.maximum(v[:, :, :, 0], v[:, :, :, 1]).permute(0, 3, 1, 2)


class TableICnnPolicy(CnnPolicy):
    """SB3's CnnPolicy with a cheap ``set_training_mode``: SB3 calls it several times per step, and
    ``Module.train``'s recursive walk costs ~0.1 ms each time on a CPU. Same effect on the Q-network."""

    def set_training_mode(self, mode: bool) -> None:
        if self.training == mode and self.q_net.training == mode:
            return
        if getattr(self, "_q_modules", None) is None:
            self._q_modules = list(self.q_net.modules())
        for module in self._q_modules:
            module.training = mode
        self.training = mode


def table_i_policy_kwargs() -> dict:
    return {"features_extractor_class": TableIExtractor, "net_arch": [], "normalize_images": True}


def to_table_i(q_network) -> TableINet:
    """A standalone :class:`TableINet` (eval mode) carrying an SB3 Q-network's weights; its input is RGB / 255."""
    net = TableINet()
    extractor = q_network.features_extractor
    net.features.load_state_dict(extractor.features.state_dict())
    for mine, theirs in zip([m for m in net.head if isinstance(m, nn.Linear)],
                            [m for m in [*extractor.hidden, *q_network.q_net] if isinstance(m, nn.Linear)]):
        mine.load_state_dict(theirs.state_dict())
    return net.eval()


class DoubleDQN(DQN):
    """SB3's DQN with the double-Q target, and an update kept cheap on a CPU.

    ``bf16``: the conv blocks of both networks run under bfloat16 autocast (CPUs with AVX512-BF16 / AMX);
    dense layers, loss, targets and optimizer state stay float32. Channels-last memory format is always used.
    ``target_cache``: keep Q_target(s') of every replay entry until the target network next changes (or the
    entry is overwritten), so each update evaluates the target network only on entries not seen since.
    It pays when the buffer is not much larger than the target interval (the paper: 500 and 500).
    ``huber_delta``: the Huber loss threshold (keras-rl's ``delta_clip``).
    ``max_grad_norm=inf`` turns gradient clipping off.

    ``pop_train_stats()`` gives the mean loss and mean Q (keras-rl's ``mean_q``: the batch mean of
    max_a Q(s, a) of the training forward) over the updates since the last call.
    """

    policy_aliases = {**DQN.policy_aliases, "CnnPolicy": TableICnnPolicy}

    def __init__(self, *args, bf16: bool = False, target_cache: bool = False, huber_delta: float = 1.0, **kwargs):
        self.bf16, self.target_cache, self.huber_delta = bf16, target_cache, huber_delta
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        self.policy.to(memory_format=torch.channels_last)
        for net in (self.q_net, self.q_net_target):
            if self.bf16 and not hasattr(net.features_extractor, "bf16"):
                raise ValueError("bf16=True needs the TableIExtractor (table_i_policy_kwargs())")
            if hasattr(net.features_extractor, "bf16"):
                net.features_extractor.bf16 = self.bf16
        if self.target_cache and self.n_envs != 1:
            raise ValueError("target_cache supports one env")
        if not self.policy.normalize_images:
            raise ValueError("DoubleDQN expects uint8 image observations scaled by 1/255 (normalize_images=True)")
        n = self.replay_buffer.buffer_size
        self._tq = torch.zeros(n, int(self.action_space.n))
        self._tq_valid = np.zeros(n, dtype=bool)
        self._stats = torch.zeros(3)  # loss sum, mean-Q sum, updates

    def invalidate_target_cache(self) -> None:
        self._tq_valid[:] = False

    def _on_step(self) -> None:
        super()._on_step()
        if self._n_calls % max(self.target_update_interval // self.n_envs, 1) == 0:
            self.invalidate_target_cache()  # the target network was just updated

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        pos = replay_buffer.pos
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        self._tq_valid[pos] = False

    def _q(self, net, obs: torch.Tensor) -> torch.Tensor:
        """``net(obs)`` for uint8 observations, converted in one go to the conv input (channels-last,
        scaled by 1/255, already bf16 when the convs run in bf16) instead of SB3's float copy and divide."""
        x = obs.contiguous(memory_format=torch.channels_last)
        x = x.to(torch.bfloat16 if self.bf16 else torch.float32).mul_(1 / 255)
        return net.q_net(net.features_extractor(x))

    @torch.no_grad()
    def _cached_target_q(self, inds: np.ndarray) -> torch.Tensor:
        missing = np.unique(inds[~self._tq_valid[inds]])
        if missing.size:
            next_obs = torch.from_numpy(self.replay_buffer.next_observations[missing, 0])
            self._tq[missing] = self._q(self.q_net_target, next_obs).float()
            self._tq_valid[missing] = True
        return self._tq[inds]

    @torch.no_grad()
    def td_target(self, next_obs: torch.Tensor, rewards: torch.Tensor, dones: torch.Tensor,
                  next_q_target: torch.Tensor | None = None) -> torch.Tensor:
        """r + gamma (1 - done) Q_target(s', argmax_a Q_online(s', a)), both networks in inference mode.

        ``next_q_target``: Q_target(s', .) when already known (the target cache).
        """
        self.policy.set_training_mode(False)
        next_actions = self._q(self.q_net, next_obs).argmax(dim=1, keepdim=True)
        if next_q_target is None:
            next_q_target = self._q(self.q_net_target, next_obs)
        next_q = next_q_target.float().gather(1, next_actions)
        return rewards + (1 - dones) * self.gamma * next_q

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self._update_learning_rate(self.policy.optimizer)
        buffer = self.replay_buffer
        for _ in range(gradient_steps):
            # the draw BaseBuffer.sample makes, keeping the indices for the target cache
            inds = np.random.randint(0, buffer.buffer_size if buffer.full else buffer.pos, size=batch_size)
            batch = buffer._get_samples(inds, env=self._vec_normalize_env)
            cached = self._cached_target_q(inds) if self.target_cache else None
            target = self.td_target(batch.next_observations, batch.rewards, batch.dones, cached)
            self.policy.set_training_mode(True)
            q_all = self._q(self.q_net, batch.observations)
            q = q_all.gather(1, batch.actions.long())
            loss = F.huber_loss(q, target, delta=self.huber_delta)
            self.policy.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if np.isfinite(self.max_grad_norm):
                nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
            with torch.no_grad():
                self._stats += torch.stack([loss.detach(), q_all.detach().max(dim=1).values.mean(),
                                            torch.ones(())])
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")

    def pop_train_stats(self) -> dict[str, float]:
        """{"loss", "mean_q", "updates"} since the last call (NaN means when there was no update)."""
        loss, mean_q, n = self._stats.tolist()
        self._stats.zero_()
        return {"loss": loss / n if n else float("nan"), "mean_q": mean_q / n if n else float("nan"),
                "updates": int(n)}
