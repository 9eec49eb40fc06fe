"""The learner's metrics lines: what ``metrics.jsonl`` carries about each SAC."""

from __future__ import annotations

from pathlib import Path

from services.run.runio import read_metrics
from tests.test_trainer import make_cfg, train


def test_learner_lines_carry_the_high_level_statistics(tmp_path: Path) -> None:
    """π_h's α, entropy and losses are logged next to π_l's (``high_*``), e.g. to follow R11's α."""
    train(tmp_path, make_cfg(steps=1200, extra=["high.auto_entropy=true"]))  # a learner line every 1000 π_l updates
    lines = [r for r in read_metrics(tmp_path / "metrics.jsonl") if r["role"] == "learner" and "low_alpha" in r]
    with_high = [r for r in lines if "high_alpha" in r]
    assert with_high and {"high_q_loss", "high_pi_loss", "high_entropy", "high_q_mean"} <= set(with_high[-1])
    assert with_high[-1]["high_alpha"] != 1.0  # auto-entropy moved it from alpha_init
