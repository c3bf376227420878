"""Every DQN training hyperparameter in one frozen dataclass, and the presets.

``paper`` is the authors' train.py (keras-rl 0.4 DQNAgent) setting for setting. What keras-rl did that this
pipeline does not copy: after each episode keras-rl stores one extra dummy transition (never sampled) and
runs one extra update, i.e. 51 updates and 51 buffer slots per 50-step episode.
"""
from __future__ import annotations

import dataclasses
from contextlib import contextmanager
from dataclasses import dataclass

import torch

from .. import accel
from ..agents.extractors import FREEZE
from ..data.grid import check_target
from ..envs.backends import BACKENDS
from ..envs.reward import VARIANTS
from ..evaluation.protocol import PAPER_EPISODES, PAPER_SEED, PAPER_STEPS
from ..fields import AT_LEAST_1, DISCOUNT, NON_NEGATIVE, POSITIVE, SEED, UNIT, number_faults

# The range of each number field (every one is also checked finite, of its type: see mjfrontal.fields).
NUMBER_RULES = {
    **dict.fromkeys(("total_steps", "max_episode_steps", "buffer_size", "batch_size", "train_freq",
                     "target_update_interval", "exploration_steps", "eval_every", "eval_episodes", "eval_steps",
                     "keep_checkpoints", "torch_threads"), AT_LEAST_1),
    **dict.fromkeys(("learning_starts", "gradient_steps", "rmsprop_eps", "rmsprop_momentum"), NON_NEGATIVE),
    **dict.fromkeys(("huber_delta", "learning_rate"), POSITIVE),
    "max_grad_norm": ("> 0, or None for no clipping", POSITIVE[1]),
    **dict.fromkeys(("rmsprop_alpha", "bn_momentum", "exploration_initial_eps", "exploration_final_eps"), UNIT),
    "gamma": DISCOUNT, "seed": SEED, "eval_seed": SEED,
}

# The speed settings None leaves to resolved(), the one place they are decided for this machine.
AUTO_FLAGS = ("bf16", "target_cache", "fused", "native")


@dataclass(frozen=True)
class SpeedPath:
    """A resolved config's speed settings, every one decided (:meth:`DQNConfig.speed`): FastDoubleDQN's flags
    and the torch thread count."""
    bf16: bool
    target_cache: bool
    fused: bool
    td_thread: bool
    native: bool
    torch_threads: int

    def flags(self) -> dict[str, bool]:
        """FastDoubleDQN's keyword arguments."""
        return {"bf16": self.bf16, "target_cache": self.target_cache, "fused": self.fused,
                "td_thread": self.td_thread, "native": self.native}


@dataclass(frozen=True)
class DQNConfig:
    preset: str = "custom"
    total_steps: int = 150_000
    max_episode_steps: int = 50
    # Replay and updates
    buffer_size: int = 10_000
    batch_size: int = 32
    learning_starts: int = 1_000  # env steps of random actions before the first update
    train_freq: int = 1  # env steps per update round
    gradient_steps: int = 1
    target_update_interval: int = 1_000  # hard copy every this many env steps
    # keras-rl's nb_max_episode_steps makes the 50th step terminal; False copies that (no bootstrap)
    bootstrap_on_truncation: bool = True
    # Loss and optimizer (RMSprop; Keras' rho is torch's alpha)
    huber_delta: float = 1.0
    learning_rate: float = 2.5e-4
    rmsprop_alpha: float = 0.9
    rmsprop_eps: float = 1e-7
    rmsprop_momentum: float = 0.0
    rmsprop_centered: bool = False
    max_grad_norm: float | None = None  # None: no clipping
    gamma: float = 0.95
    # Batch norm running statistics: torch's momentum, 1 - Keras' (Keras 0.99 -> 0.01)
    bn_momentum: float = 0.01
    # Linear epsilon-greedy schedule, in env steps (keras-rl's LinearAnnealedPolicy)
    exploration_initial_eps: float = 1.0
    exploration_final_eps: float = 0.1
    exploration_steps: int = 75_000
    # Evaluation (the paper's protocol) and checkpoints
    eval_every: int = 100_000
    eval_episodes: int = PAPER_EPISODES
    eval_steps: int = PAPER_STEPS
    eval_seed: int = PAPER_SEED
    # the split whose mean reward picks best.safetensors: "train", as the paper chose; "test" for a set whose
    # test split is held-out procedural persons (the sim-to-real set), never for the real HPID's test persons
    select_on: str = "train"
    # At the end, the uniform average of the trained checkpoints' weights (as SWAD does for domain
    # generalisation) is scored like a checkpoint and becomes best.safetensors when its reward on the select_on
    # split is at least the best checkpoint's. The sim-to-real recipe's checkpoints differ by 5-10 degrees on
    # real faces where the held-out procedural persons barely tell them apart
    average: bool = False
    # keep that average as best.safetensors whatever its reward (rule 24-6, docs/sim2real-recipe.md); needs
    # ``average``
    keep_average: bool = False
    # DrQ's random shift of the online estimate's observations by up to this many pixels, targets clean
    # (SVEA; agents/augment.py); 0: none, as the paper
    augment_shift: int = 0
    # Start the convolutions and the 128-64 dense layers from a Table I network we trained (a pose regressor,
    # a DQN or a continuous agent .safetensors; agents.init_from); None: from scratch. freeze: keep its
    # "convolutions" (and their batch norm statistics) fixed, training the dense layers, or its whole "trunk",
    # training the Q head alone
    init_from: str | None = None
    freeze: str = "none"
    keep_checkpoints: int = 2  # full checkpoints (with the replay buffer) kept; weights files are all kept
    # Environment
    backend: str = "lookup"
    # the protocol's evaluations' backend; None: backend's. The flown billboard's frames are the replay's, to
    # the bit (tests/test_training_flown.py), so a run that flies may score on the replay at a fraction of the cost
    eval_backend: str | None = None
    reward: str = "reference"
    target: tuple[float, float] = (0.0, 0.0)  # the shot's (tilt, pan), as the env's target: (0, 0) is frontal
    seed: int = 1
    # Speed: None means auto. bf16: where the CPU has native bf16. target_cache: where the buffer is at most
    # 16 target intervals (each update then evaluates the target network on fewer samples than a batch).
    # torch_threads: 1 -- a batch-32 update of this small network gains ~1.3x from a second thread on an
    # idle CPU, but loses 3-100x when another process holds a core (every parallel op then waits for a
    # descheduled thread), as on a shared machine.
    # fused: batch norm, pool and relu of the training forward/backward as one C++ kernel each way
    # (mjfrontal.accel.kernels, compiled on first use); None means where a compiler builds it. The same
    # function float rounding aside, so it is off by default to keep the shipped default-preset runs
    # reproducible to the digit, and on (auto) for the paper preset, whose 800k steps it is for.
    bf16: bool | None = None
    torch_threads: int | None = None
    target_cache: bool | None = None
    fused: bool | None = False
    # td_thread: the double-Q target's next-state evaluation on a second thread beside the training
    # forward (the same target either way); pays on a machine with a second core free for it.
    td_thread: bool = False
    # native: with fused and target_cache, each update is one C++ call (mjfrontal.accel.cpp_update, a
    # torch extension compiled on first use; the same ops as the Python fused path, to the bit). None means
    # where it builds.
    native: bool | None = None

    def __post_init__(self):
        bad = []
        try:  # a JSON list reads back as a tuple; the target must be a shot a drone can take
            object.__setattr__(self, "target", check_target(self.target, "target"))
        except (TypeError, ValueError) as exc:
            bad.append(str(exc))
        bad += number_faults(self, NUMBER_RULES)
        if self.backend not in BACKENDS:
            bad.append(f"backend={self.backend!r} (expected one of {BACKENDS})")
        if self.eval_backend is not None and self.eval_backend not in BACKENDS:
            bad.append(f"eval_backend={self.eval_backend!r} (expected one of {BACKENDS}, or None: backend's)")
        if self.reward not in VARIANTS:
            bad.append(f"reward={self.reward!r} (expected one of {VARIANTS})")
        if isinstance(self.augment_shift, int) and not 0 <= self.augment_shift <= 16:
            bad.append(f"augment_shift={self.augment_shift!r} (expected [0, 16] pixels)")
        if self.freeze not in FREEZE:
            bad.append(f"freeze={self.freeze!r} (expected one of {FREEZE})")
        elif self.freeze != "none" and (self.fused or self.native):
            bad.append(f"freeze={self.freeze!r} with fused or native (a frozen part runs unfused)")
        if self.init_from is not None and not isinstance(self.init_from, str):
            bad.append(f"init_from={self.init_from!r} (expected a path string or None)")
        bad += self._flag_errors()
        if self.select_on not in ("train", "test"):
            bad.append(f"select_on={self.select_on!r} (expected 'train' or 'test')")
        if bad:
            raise ValueError("invalid DQN config: " + ", ".join(bad))

    def _flag_errors(self) -> list[str]:
        bad = [f"{name}={getattr(self, name)!r} (expected True or False)"
               for name in ("average", "keep_average", "td_thread") if not isinstance(getattr(self, name), bool)]
        bad += [f"{name}={getattr(self, name)!r} (expected True, False or None for auto)" for name in AUTO_FLAGS
                if getattr(self, name) is not None and not isinstance(getattr(self, name), bool)]
        if self.keep_average is True and not self.average:
            bad.append("keep_average=True without average (the average it keeps is made only with average=True)")
        return bad

    @property
    def exploration_fraction(self) -> float:
        """SB3's form of the schedule: a fraction of ``total_steps`` (above 1 when it outlasts the run)."""
        return self.exploration_steps / self.total_steps

    def epsilon(self, step: int) -> float:
        """The exploration rate after ``step`` env steps."""
        frac = min(step / self.exploration_steps, 1.0)
        return self.exploration_initial_eps + frac * (self.exploration_final_eps - self.exploration_initial_eps)

    def replace(self, **changes) -> DQNConfig:
        return dataclasses.replace(self, **changes)

    def resolved(self) -> DQNConfig:
        """The config with the auto settings (None) decided for this machine: the only place they are decided.
        FastDoubleDQN takes the resolved flags as they are."""
        resolved = self.replace(
            bf16=bf16_supported() if self.bf16 is None else self.bf16,
            torch_threads=self.torch_threads or 1,
            target_cache=(self.buffer_size <= 16 * self.target_update_interval if self.target_cache is None
                          else self.target_cache),
            fused=(accel.kernels_available() and self.freeze == "none") if self.fused is None else self.fused)
        if resolved.native is None:
            native = (not resolved.augment_shift and resolved.freeze == "none"
                      and accel.native_default(bool(resolved.fused), bool(resolved.target_cache)))
            resolved = resolved.replace(native=native)
        return resolved

    def speed(self) -> SpeedPath:
        """The speed settings of a resolved config; an unresolved one (an auto setting left None) is refused."""
        names = [f.name for f in dataclasses.fields(SpeedPath)]
        undecided = [name for name in names if getattr(self, name) is None]
        if undecided:
            raise ValueError(f"{', '.join(undecided)} not decided: pass config.resolved(), not the config")
        return SpeedPath(**{name: getattr(self, name) for name in names})

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> DQNConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        if "shot" in data and "target" not in data:  # its name before, in older run folders
            data = {("target" if k == "shot" else k): v for k, v in data.items()}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown DQN config field(s) {sorted(unknown)}")
        return cls(**data)


PAPER = DQNConfig(
    preset="paper", total_steps=800_000, max_episode_steps=50, buffer_size=500, batch_size=32,
    learning_starts=500, train_freq=1, gradient_steps=1, target_update_interval=500,
    bootstrap_on_truncation=False, huber_delta=1.0, learning_rate=5e-5, rmsprop_alpha=0.9, rmsprop_eps=1e-7,
    max_grad_norm=None, gamma=0.95, bn_momentum=0.01, exploration_initial_eps=1.0, exploration_final_eps=0.1,
    exploration_steps=900_000, eval_every=100_000, eval_episodes=PAPER_EPISODES, seed=1, fused=None, td_thread=True)

# A first run on a CPU laptop (75k steps, ~15 min here at 87 steps/s): a replay pool 20x the paper's, a 5x
# learning rate, exploration over the whole run, time limits bootstrapped (the state does not show the step
# count), evaluations every 25k steps. On the HPID it passes the paper's test error by 25k steps and halves it
# by 50k (models/dqn-default-hpid.safetensors).
DEFAULT = DQNConfig(
    preset="default", total_steps=75_000, buffer_size=10_000, batch_size=32, learning_starts=1_000,
    target_update_interval=1_000, bootstrap_on_truncation=True, learning_rate=2.5e-4, max_grad_norm=None,
    gamma=0.95, exploration_steps=75_000, exploration_final_eps=0.1, eval_every=25_000)

# For tests: a few hundred steps, short evaluations.
SMOKE = DQNConfig(
    preset="smoke", total_steps=400, buffer_size=200, batch_size=16, learning_starts=100,
    target_update_interval=100, learning_rate=1e-4, exploration_steps=300, eval_every=200, eval_episodes=10,
    seed=0)

PRESETS = {"paper": PAPER, "default": DEFAULT, "smoke": SMOKE}


def get_preset(name: str, **overrides) -> DQNConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}: expected one of {sorted(PRESETS)}")
    return PRESETS[name].replace(**overrides)


@contextmanager
def torch_threads(n: int):
    """Run the block with ``n`` torch threads, then restore the caller's setting."""
    saved = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(saved)


def bf16_supported() -> bool:
    """oneDNN can run bf16 here and the CPU does it natively (AVX512-BF16 or AMX-BF16), not emulated."""
    if not (torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported()):
        return False
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line for line in f if line.startswith("flags")), "").split()
    except OSError:
        return False
    return "avx512_bf16" in flags or "amx_bf16" in flags


def check_freeze(config: DQNConfig) -> None:
    """Refuse ``freeze`` without ``init_from``: it would keep random layers fixed and train, without a word."""
    if config.freeze != "none" and not config.init_from:
        raise ValueError(f"freeze={config.freeze!r} needs init_from (the network whose layers it keeps fixed); "
                         "without one, random layers would be frozen")
