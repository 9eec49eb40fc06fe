"""bench/eval_checkpoint.py replays the run's own evaluation from a checkpoint, and swaps φ on request."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.eval_checkpoint import evaluate_checkpoint
from services.runio import find_checkpoint, read_metrics
from tests.test_trainer import make_cfg, train


def test_final_checkpoint_reproduces_the_final_evaluation(tmp_path: Path) -> None:
    cfg = make_cfg(steps=400, extra=["eval.episodes=3"])
    train(tmp_path, cfg)
    last = [r for r in read_metrics(tmp_path / "metrics.jsonl") if r["role"] == "evaluator"][-1]
    ckpt = find_checkpoint(tmp_path, "latest")
    row = evaluate_checkpoint(ckpt, episodes=3)
    assert row["env_steps"] == last["env_steps"] == 400
    assert row["success_rate"] == last["eval_success_rate"]
    assert row["steps_mean"] == pytest.approx(last["eval_steps_mean"])
    assert row["final_dist_mean"] == pytest.approx(last["eval_final_dist"])
    # φ taken from the same checkpoint changes nothing; the row names where it came from
    same = evaluate_checkpoint(ckpt, episodes=3, phi_from=ckpt)
    assert same["phi_from"] == str(ckpt)
    assert same["final_dist_mean"] == pytest.approx(row["final_dist_mean"])
