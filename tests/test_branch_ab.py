"""lesc_lab/branch_ab.py: a run's training episodes and evaluations inside one env-step window."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from lesc_lab.branch_ab import summarise_window


def test_summarise_window_keeps_only_the_window(tmp_path: Path) -> None:
    rows = [{"role": "actor", "kind": "train", "env_steps": s, "max_travel": t, "maze_progress": m, "success": False}
            for s, t, m in ((100, 9.0, 9.0), (200, 2.0, 4.0), (300, 4.0, 6.0), (400, 7.0, 8.0))]
    rows += [{"role": "actor", "kind": "eval", "env_steps": 300, "max_travel": 50.0},  # not a training episode
             {"role": "evaluator", "env_steps": 300, "eval_success_rate": 0.25},
             {"role": "evaluator", "env_steps": 500, "eval_success_rate": 1.0}]
    (tmp_path / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in rows) + "\n{torn")
    out = summarise_window(tmp_path, 100, 400)  # (lo, hi]: the episodes ending at 200, 300 and 400
    assert out["episodes"] == 3 and out["env_steps_reached"] == 500
    assert out["max_travel"] == pytest.approx(13.0 / 3) and out["max_travel_max"] == 7.0
    assert out["maze_progress"] == pytest.approx(6.0) and out["maze_progress_max"] == 8.0
    assert out["evals"] == [[300, 0.25]]
