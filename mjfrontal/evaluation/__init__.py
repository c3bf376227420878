"""The paper's evaluation protocol, and the every-start protocol beside it."""
from .protocol import (
                       PAPER_EPISODES,
                       PAPER_SEED,
                       PAPER_STEPS,
                       PersonResult,
                       SplitResult,
                       as_dicts,
                       bias_table,
                       evaluate,
                       evaluate_split,
                       every_start_options,
                       markdown_table,
                       protocol_starts,
)

__all__ = ["PAPER_EPISODES", "PAPER_SEED", "PAPER_STEPS", "PersonResult", "SplitResult", "as_dicts", "bias_table",
           "evaluate", "evaluate_split", "every_start_options", "markdown_table", "protocol_starts"]
