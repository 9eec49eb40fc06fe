"""bench/campaign.py: the committed plan loads, --only picks entries by dir prefix or group, and a run is
finished only at its entry's budget."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.campaign import DEFAULT_PLAN, load_plan, pending, progress_of, select_entries
from bench.learn import finished, summarise


def test_committed_plan_loads_with_unique_dirs() -> None:
    plan = load_plan(DEFAULT_PLAN)
    dirs = [r["dir"] for r in plan]
    assert len(dirs) == len(set(dirs))
    assert all(d.startswith(("long/", "ab/")) for d in dirs)


def test_only_matches_dirs_by_prefix_and_groups_by_substring() -> None:
    plan = load_plan(DEFAULT_PLAN)
    assert [r["dir"] for r in select_entries(plan, ["long/AntMaze-v0-lesc-s0"])] == ["long/AntMaze-v0-lesc-s0"]
    point = select_entries(plan, ["long/PointMaze-v0-lesc-s"])
    assert sorted(r["seed"] for r in point) == [0, 1, 2]
    assert {r["group"] for r in select_entries(plan, ["learn_PointMaze_R10_R4"])} == {"learn_PointMaze_R10_R4"}
    with pytest.raises(SystemExit, match="no entry"):
        select_entries(plan, ["AntMaze-v0-lesc-s0"])  # a bare run name is neither a dir prefix nor a group


def test_a_raised_budget_makes_a_finished_run_unfinished(tmp_path: Path) -> None:
    run = tmp_path / "long" / "AntMaze-v0-lesc-s0"
    assert progress_of(run, 1000) == (0, "not started")
    run.mkdir(parents=True)
    rows = [{"role": "actor", "env_steps": 400}, {"role": "learner", "event": "done", "env_steps": 1000}]
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert finished(run, 1000) and progress_of(run, 1000) == (1000, "finished")
    # the "2M if not solved by 1M": the same run under a larger budget resumes
    assert not finished(run, 2000) and progress_of(run, 2000) == (1000, "unfinished")

    # a retired entry is never started again, whatever its run directory holds
    plan = [{"dir": "long/AntMaze-v0-lesc-s0", "steps": 2000}, {"dir": "ab/gone", "steps": 10, "retired": "why"},
            {"dir": "long/new", "steps": 10}]
    assert [r["dir"] for r in pending(plan, tmp_path)] == ["long/AntMaze-v0-lesc-s0", "long/new"]


def test_summarise_finds_the_dip_after_the_first_high_and_the_freeze(tmp_path: Path) -> None:
    lines = [{"time": float(i), "role": "evaluator", "env_steps": s, "eval_success_rate": v}
             for i, (s, v) in enumerate(((25_000, 0.1), (50_000, 0.9), (75_000, 0.4), (100_000, 1.0)))]
    lines.insert(3, {"time": 2.5, "role": "learner", "event": "freeze", "env_steps": 75_000})
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
    rec = summarise(tmp_path, 0.8)
    assert rec["evals"][0] == [25_000, 0.1] and len(rec["evals"]) == 4 and rec["first_step_at_0.8"] == 50_000
    assert rec["min_after_first_0.8"] == 0.4 and rec["freeze_at"] == 75_000
