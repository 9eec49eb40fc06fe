"""The one table of update-to-data ratios (docs/algorithm.md §3.11), a pure function of the config.

The learner core owes updates by it, the split low learner owes π_l's by its ``low`` row, and
:func:`services.run.runio.achieved_ratios` divides by it, so the three can never disagree.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from lesc_core.config import RunConfig


@dataclass(frozen=True)
class Ratio:
    """``utd`` updates per env step, counted from ``since``: the start of ``train`` or of the run."""

    utd: float
    since: Literal["train", "start"]
    bundle: Literal["actor", "planner"]  # the bundle its networks are shipped in


def update_ratios(cfg: RunConfig) -> dict[str, Ratio]:
    """Every component's ratio: low / flat ``utd.low``; π_h one per high-level transition (1/c) over train;
    RND ``rnd.utd`` over all steps; V ``value.utd`` over train."""
    if cfg.algo == "flat":
        return {"flat": Ratio(cfg.utd.low, "train", "actor")}
    return {"low": Ratio(cfg.utd.low, "train", "actor"), "high": Ratio(1.0 / cfg.task.c, "train", "actor"),
            "rnd": Ratio(cfg.rnd.utd, "start", "planner"), "v": Ratio(cfg.value.utd, "train", "planner")}
