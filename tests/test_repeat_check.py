"""lesc_lab/repeat_check.py: a run started again from zero against its committed record."""

from __future__ import annotations

import json
from pathlib import Path

from lesc_lab.repeat_check import compare_run


def _metrics(run_dir: Path, evals: list[tuple[int, float]], phi: list[tuple[int, float]]) -> None:
    run_dir.mkdir(parents=True)
    rows = [{"role": "evaluator", "env_steps": s, "eval_success_rate": v} for s, v in evals]
    rows += [{"role": "learner", "event": "phi_commit", "env_steps": s, "phi_rms_move": m, "phi_scale_ratio": 1.0}
             for s, m in phi]
    (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))


def test_a_repeat_agrees_at_every_common_step_and_a_difference_is_named(tmp_path: Path) -> None:
    record = [[1000, 0.0], [2000, 0.5], [3000, 0.9]]
    commits = [{"env_steps": 1000, "phi_rms_move": None, "phi_scale_ratio": None},
               {"env_steps": 2000, "phi_rms_move": 0.3567, "phi_scale_ratio": 1.0}]
    _metrics(tmp_path / "same", [(1000, 0.0), (2000, 0.5)], [(2000, 0.3567)])
    found = compare_run(tmp_path / "same", record, commits)
    assert found["repeats"] and found["evals_compared"] == 2 and found["phi_commits_compared"] == 1
    _metrics(tmp_path / "other", [(1000, 0.0), (2000, 0.5), (3000, 0.8)], [(2000, 0.3567 * (1 + 1e-6))])
    found = compare_run(tmp_path / "other", record, commits)
    assert not found["repeats"] and found["first_eval_difference"] == 3000 and found["first_phi_difference"] == 2000
    assert found["evals_equal"] == 2
