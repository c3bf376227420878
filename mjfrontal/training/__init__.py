"""Training: the recipes and :func:`train`, the one way to run one; the DQN config and presets, the training loop,
checkpoints and trained weights."""
from ..agents.qnet import load_qnet, rgb01_preprocess, save_qnet
from ..agents.weights import WeightsError
from .checkpoint import CheckpointError, latest_checkpoint, list_checkpoints
from .config import PRESETS, DQNConfig, get_preset
from .recipes import RECIPES, Recipe, get_recipe, train


def train_dqn(*args, **kwargs) -> dict:
    """See :func:`mjfrontal.training.dqn.train_dqn` (imported on first use: it pulls in tensorboard)."""
    from .dqn import train_dqn as _train

    return _train(*args, **kwargs)


__all__ = ["CheckpointError", "DQNConfig", "PRESETS", "RECIPES", "Recipe", "WeightsError", "get_preset", "get_recipe",
           "latest_checkpoint", "list_checkpoints", "load_qnet", "rgb01_preprocess", "save_qnet", "train", "train_dqn"]
