"""The paper's evaluation protocol."""
from .protocol import (PAPER_EPISODES, PAPER_SEED, PAPER_STEPS, SplitResult, as_dicts, evaluate, evaluate_split,
                       markdown_table, protocol_starts)

__all__ = ["PAPER_EPISODES", "PAPER_SEED", "PAPER_STEPS", "SplitResult", "as_dicts", "evaluate",
           "evaluate_split", "markdown_table", "protocol_starts"]
